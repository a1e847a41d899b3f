"""Shopper sessions: enter, visit a random list of departments with stops, backtrack, check out, exit.

`simulate_shopper_sessions` returns ground-truth-like points in POINT_SCHEMA (source "simulated")
without rendering anything, fast enough to fill the dashboards with a week of data.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from backend.domain import trajectory
from backend.domain.dwell import dwell_by_zone
from backend.domain.spec import StoreSpec
from backend.domain.trajectory import POINT_SCHEMA
from backend.domain.zones import zone_of_points
from worker.sim import geometry
from worker.sim.paths import Planner, Track
from worker.sim.textures import rng_for

OPEN_HOUR, CLOSE_HOUR = 8, 21
# relative shopper arrivals per opening hour (8..20) and weekday (Mon..Sun)
HOURLY = np.array([0.5, 0.7, 0.9, 1.0, 1.3, 1.1, 0.8, 0.8, 1.0, 1.4, 1.6, 1.3, 0.7])
WEEKDAY = np.array([0.9, 0.85, 0.9, 1.0, 1.25, 1.5, 0.6])
# how often departments make it onto a shopping list
POPULAR = {"produce": 3.0, "dairy": 2.5, "bakery": 2.0, "beverages": 1.8, "meat & fish": 1.6}


@dataclass(frozen=True)
class ShopperProfile:
    """How long and how busy a shopping trip is."""

    min_departments: int = 3
    max_departments: int = 9
    stops_per_zone: tuple[int, int] = (1, 3)
    dwell_median_s: float = 45.0  # lognormal dwell per stop
    dwell_sigma: float = 0.8
    checkout_median_s: float = 120.0
    backtrack_p: float = 0.3
    speed: tuple[float, float] = (0.55, 1.2)


SHORT = ShopperProfile(
    2, 3, (1, 2), 5.0, 0.5, 12.0, 0.3, (0.7, 1.2)
)  # 1-3 minute rendered sessions


class ShopperSim:
    """Plans shopper trips in one store (the planner and stop anchors are reused across sessions)."""

    def __init__(self, spec: StoreSpec, seed: int = 0, anchors_per_zone: int = 6) -> None:
        self.spec = spec
        self.planner = Planner(spec)
        pts = self.planner.node_xy(np.arange(len(self.planner.free_idx)))
        zid = geometry.zone_of(spec, pts[:, 0], pts[:, 1])
        # stop spots: free cells with extra room (a parked cart must not block the aisle wall)
        roomy = ~geometry.blocked(spec, pts[:, 0], pts[:, 1], 0.6)
        rng = rng_for("anchors", spec.slug, seed)
        self.anchors: dict[int, np.ndarray] = {}
        for z in spec.zones:
            cand = np.flatnonzero((zid == z.id) & roomy)
            if len(cand) == 0:
                cand = np.flatnonzero(zid == z.id)
            if len(cand) == 0:
                continue
            pick = np.sort(rng.choice(cand, size=min(anchors_per_zone, len(cand)), replace=False))
            self.anchors[z.id] = pick
        self.zone_weight = np.array(
            [
                POPULAR.get(z.department, 1.0) if z.id in self.anchors else 0.0
                for z in sorted(spec.zones, key=lambda z: z.id)
            ]
        )
        # queue spot 1.5 m in front of each checkout (front of the store at y = 0), out 1.4 m behind
        lanes = [(c[0], c[1] + 1.5) for c in spec.checkouts] or [(spec.width_m / 2, 2.0)]
        self.lanes = lanes
        ent = spec.entrance or lanes[0]
        self.entrance = (float(ent[0]), float(ent[1]))
        ex = spec.exit or self.entrance
        self.exit = (float(ex[0]), float(ex[1]))
        sources = [int(a) for arr in self.anchors.values() for a in arr]
        sources += [self.planner.snap(p) for p in [self.entrance, self.exit, *lanes]]
        self.planner.precompute(sources)

    def plan(self, rng: np.random.Generator, profile: ShopperProfile) -> Track:
        """One trip as a timed Track, starting at the entrance at t = 0."""
        pr = profile
        n_dep = int(rng.integers(pr.min_departments, pr.max_departments + 1))
        w = self.zone_weight / self.zone_weight.sum()
        n_dep = min(n_dep, int((w > 0).sum()))
        zones = list(rng.choice(len(w), size=n_dep, replace=False, p=w))
        # visit in a roughly sensible order: greedy nearest next zone, then some backtracking
        order: list[int] = []
        cur = np.asarray(self.entrance)
        left = list(zones)
        while left:
            cents = [self.planner.node_xy(self.anchors[z][:1])[0] for z in left]
            d = [float(np.hypot(*(c - cur))) * rng.uniform(0.7, 1.3) for c in cents]
            nxt = left.pop(int(np.argmin(d)))
            order.append(nxt)
            cur = self.planner.node_xy(self.anchors[nxt][:1])[0]
        if len(order) >= 2 and rng.random() < pr.backtrack_p:
            order.append(order[int(rng.integers(0, len(order) - 1))])
        track = Track()
        track.start(self.entrance, np.pi / 2)
        for z in order:
            n_stops = int(rng.integers(pr.stops_per_zone[0], pr.stops_per_zone[1] + 1))
            for a in rng.choice(
                self.anchors[z], size=min(n_stops, len(self.anchors[z])), replace=False
            ):
                goal = tuple(self.planner.node_xy(np.array([a]))[0])
                self._go(track, goal, rng, pr)
                track.dwell(
                    float(
                        np.clip(
                            rng.lognormal(np.log(pr.dwell_median_s), pr.dwell_sigma), 2.0, 600.0
                        )
                    )
                )
        lane = self.lanes[int(rng.integers(len(self.lanes)))]
        self._go(track, lane, rng, pr)
        track.dwell(float(np.clip(rng.lognormal(np.log(pr.checkout_median_s), 0.5), 5.0, 900.0)))
        self._go(track, (lane[0], lane[1] - 2.9) if self.spec.checkouts else self.exit, rng, pr)
        self._go(track, self.exit, rng, pr)
        return track

    def _go(
        self, track: Track, goal: tuple[float, float], rng: np.random.Generator, pr: ShopperProfile
    ) -> None:
        cur = (track.x[-1], track.y[-1])
        if np.hypot(goal[0] - cur[0], goal[1] - cur[1]) < 0.1:
            return
        track.drive(self.planner.route(cur, goal), float(rng.uniform(*pr.speed)))


def session_start(
    rng: np.random.Generator, start_date: dt.date, days: int, duration_s: float
) -> dt.datetime:
    """A start time within opening hours, busier at lunch, after work and on weekends."""
    dates = [start_date + dt.timedelta(days=i) for i in range(days)]
    wd = np.array([WEEKDAY[d.weekday()] for d in dates])
    day = dates[int(rng.choice(len(dates), p=wd / wd.sum()))]
    hour = OPEN_HOUR + int(rng.choice(len(HOURLY), p=HOURLY / HOURLY.sum()))
    close = dt.datetime(day.year, day.month, day.day, CLOSE_HOUR, tzinfo=dt.UTC)
    start = dt.datetime(day.year, day.month, day.day, hour, tzinfo=dt.UTC) + dt.timedelta(
        seconds=float(rng.uniform(0, 3600))
    )
    latest = close - dt.timedelta(seconds=duration_s)
    return min(start, latest).replace(microsecond=0)


def points_table(
    spec: StoreSpec,
    session_id: str,
    start: dt.datetime,
    samples: dict[str, np.ndarray],
    source: str,
) -> pa.Table:
    """Samples of one session (``Track.sample``) as trajectory rows, zones by the domain rule."""
    xy = np.stack([samples["x"], samples["y"]], axis=1)
    return trajectory.points_table(
        store_id=spec.slug,
        t=samples["t"],
        xy=xy,
        uv=np.stack([samples["u"], samples["v"]], axis=1),
        zone_id=zone_of_points(spec, xy),
        source=source,
        session_id=session_id,
        start=start,
    )


def simulate_shopper_sessions(
    spec: StoreSpec,
    n: int,
    seed: int = 0,
    start_date: dt.date = dt.date(2024, 3, 4),
    days: int = 7,
    fps: float = 1.0,
    profile: ShopperProfile | None = None,
) -> pa.Table:
    """``n`` shopper sessions spread over ``days`` of opening hours, as POINT_SCHEMA rows (no video)."""
    sim = ShopperSim(spec, seed)
    prof = profile or ShopperProfile()
    tables = []
    for i in range(n):
        rng = rng_for("session", spec.slug, seed, i)
        track = sim.plan(rng, prof)
        times = np.arange(0.0, track.duration, 1.0 / fps)
        start = session_start(rng, start_date, days, track.duration)
        tables.append(
            points_table(spec, f"sim-{seed}-{i:05d}", start, track.sample(times), "simulated")
        )
    if not tables:
        return POINT_SCHEMA.empty_table()
    return pa.concat_tables(tables)


def dwell_and_visits(
    zone_ids: np.ndarray, t: np.ndarray, duration: float, names: dict[int, str]
) -> tuple[dict[str, object], list[dict[str, object]]]:
    """Seconds per zone and the zone visit sequence (``backend.domain.dwell``: each sample holds
    until the next, the last until ``duration``; samples in no zone count for none)."""
    zone_ids = np.asarray(zone_ids, np.int64)
    n_zones = int(zone_ids.max()) + 1 if len(zone_ids) else 0
    seconds = dwell_by_zone(t, zone_ids, n_zones, end=duration, max_gap_s=None)
    present = sorted({int(z) for z in zone_ids.tolist() if z >= 0})
    per = {z: float(seconds[z]) for z in present}
    dwell = {
        "total_s": round(float(duration), 3),
        "zones": [
            {"zone_id": z, "name": names.get(z, "outside"), "seconds": round(s, 3)}
            for z, s in sorted(per.items())
        ],
    }
    visits: list[dict[str, object]] = []
    start = 0
    for i in range(1, len(zone_ids) + 1):
        if i == len(zone_ids) or zone_ids[i] != zone_ids[start]:
            end_t = float(t[i]) if i < len(zone_ids) else float(duration)
            z = int(zone_ids[start])
            visits.append(
                {
                    "zone_id": z,
                    "name": names.get(z, "outside"),
                    "enter_t": round(float(t[start]), 3),
                    "exit_t": round(end_t, 3),
                }
            )
            start = i
    return dwell, visits
