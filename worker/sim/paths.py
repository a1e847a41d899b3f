"""Cart motion: grid shortest paths around obstacles, smoothing, and a timed trajectory.

A `Planner` finds collision-free routes on a 0.2 m grid (cells closer than the cart's clearance to
an obstacle are blocked; the cost prefers corridor centres), string-pulls them into straight
segments and rounds the corners. A `Track` turns routes into time: cruise speed per leg, slowing
for turns (bounded turn rate) and ramps with bounded acceleration, dwell at stops and rotation in
place where the heading must change at a stop.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from backend.domain.spec import StoreSpec
from worker.sim import geometry

Pt = tuple[float, float]

CELL_M = 0.2
CLEARANCE_M = 0.45
MAX_SPEED = 1.3
ACCEL = 0.4  # m/s²
TURN_RATE = 0.9  # rad/s while driving
ROTATE_RATE = 1.0  # rad/s when turning in place
DS = 0.05  # dense sampling step along a path, metres


class Planner:
    """Shortest collision-free paths on a clearance grid over a StoreSpec."""

    def __init__(
        self,
        spec: StoreSpec,
        cell_m: float = CELL_M,
        clearance_m: float = CLEARANCE_M,
        smooth_margin_m: float | None = None,
    ) -> None:
        """``smooth_margin_m``: how close rounded corners may come to an obstacle (default
        ``clearance_m - 0.2``)."""
        self.spec = spec
        self.grid = geometry.Grid.for_spec(spec, cell_m)
        gx, gy = self.grid.centres()
        self.blocked = geometry.blocked(spec, gx, gy, clearance_m)
        near = geometry.blocked(spec, gx, gy, clearance_m + 0.35)
        self.free_idx = np.flatnonzero(~self.blocked.ravel())
        ny, nx = self.blocked.shape
        node = np.full(ny * nx, -1, np.int64)
        node[self.free_idx] = np.arange(len(self.free_idx))
        self.node = node.reshape(ny, nx)
        rows, cols, w = [], [], []
        for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = self.node[max(0, -dy) : ny - max(0, dy), max(0, -dx) : nx - max(0, dx)]
            b = self.node[
                max(0, dy) : ny + min(0, dy) or None, max(0, dx) : nx + min(0, dx) or None
            ]
            na = near[max(0, -dy) : ny - max(0, dy), max(0, -dx) : nx - max(0, dx)]
            ok = (a >= 0) & (b >= 0)
            # corridor centres are cheaper than the margins next to shelves
            cost = np.hypot(dx, dy) * cell_m * np.where(na, 1.6, 1.0)
            rows.append(a[ok])
            cols.append(b[ok])
            w.append(cost[ok])
        r, c, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
        n = len(self.free_idx)
        self.graph = coo_matrix((np.r_[ww, ww], (np.r_[r, c], np.r_[c, r])), shape=(n, n)).tocsr()
        self._pred: dict[int, np.ndarray] = {}
        # fine raster used to check smoothed curves quickly (looser than the planning clearance)
        self.fine = geometry.Grid.for_spec(spec, 0.05)
        fx, fy = self.fine.centres()
        margin = clearance_m - 0.2 if smooth_margin_m is None else smooth_margin_m
        self.fine_blocked = geometry.blocked(spec, fx, fy, margin)

    def snap(self, p: Pt) -> int:
        """Graph node of the free cell nearest to p."""
        iy, ix = self.grid.index(np.array([p[0]]), np.array([p[1]]))
        nd = int(self.node[iy[0], ix[0]])
        if nd >= 0:
            return nd
        fy, fx = np.unravel_index(self.free_idx, self.blocked.shape)
        d = (fy - iy[0]) ** 2 + (fx - ix[0]) ** 2
        return int(np.argmin(d))

    def node_xy(self, nodes: np.ndarray) -> np.ndarray:
        fy, fx = np.unravel_index(self.free_idx[nodes], self.blocked.shape)
        return np.stack([(fx + 0.5) * self.grid.cell_m, (fy + 0.5) * self.grid.cell_m], axis=1)

    def precompute(self, sources: Sequence[int]) -> None:
        """Run Dijkstra from many source nodes at once (cached predecessors)."""
        todo = sorted({int(s) for s in sources} - set(self._pred))
        if todo:
            _d, pred = dijkstra(self.graph, indices=todo, return_predecessors=True)
            for i, s in enumerate(todo):
                self._pred[s] = pred[i]

    def route(self, a: Pt, b: Pt) -> np.ndarray:
        """A smoothed collision-free polyline (N, 2) from a to b."""
        na, nb = self.snap(a), self.snap(b)
        self.precompute([na])
        pred = self._pred[na]
        chain = [nb]
        while chain[-1] != na:
            p = int(pred[chain[-1]])
            if p < 0:
                raise ValueError(f"no free path from {a} to {b}")
            chain.append(p)
        pts = self.node_xy(np.asarray(chain[::-1]))
        pts = (
            np.vstack([np.asarray(a), pts[1:-1], np.asarray(b)])
            if len(pts) > 2
            else np.array([a, b], float)
        )
        return self._smooth(self._pull(pts))

    def _pull(self, pts: np.ndarray) -> np.ndarray:
        """String pulling: keep only the corners needed for line of sight on the clearance grid."""
        out = [pts[0]]
        i = 0
        n = len(pts)
        while i < n - 1:
            j = n - 1
            while j > i + 1 and not geometry.segment_is_free(
                self.blocked, self.grid, tuple(pts[i]), tuple(pts[j])
            ):
                j = max(i + 1, i + (j - i) // 2) if j - i > 8 else j - 1
            out.append(pts[j])
            i = j
        return np.asarray(out)

    def _smooth(self, pts: np.ndarray, iters: int = 3) -> np.ndarray:
        """Chaikin corner cutting, kept only while it stays clear of obstacles."""
        cur = pts
        for _ in range(iters):
            if len(cur) < 3:
                break
            q = 0.75 * cur[:-1] + 0.25 * cur[1:]
            r = 0.25 * cur[:-1] + 0.75 * cur[1:]
            mid = np.empty((2 * (len(cur) - 1), 2))
            mid[0::2], mid[1::2] = q, r
            cand = np.vstack([cur[:1], mid[1:-1], cur[-1:]])
            dense = resample(cand, 0.1)
            iy, ix = self.fine.index(dense[:, 0], dense[:, 1])
            if self.fine_blocked[iy, ix].any():
                break
            cur = cand
        return cur


def resample(poly: np.ndarray, ds: float) -> np.ndarray:
    """Points every ``ds`` metres along a polyline (ends included)."""
    seg = np.hypot(*np.diff(poly, axis=0).T)
    keep = np.r_[True, seg > 1e-9]
    poly = poly[keep]
    if len(poly) < 2:
        return poly.copy()
    cum = np.r_[0.0, np.cumsum(np.hypot(*np.diff(poly, axis=0).T))]
    n = max(2, int(np.ceil(cum[-1] / ds)) + 1)
    s = np.linspace(0.0, cum[-1], n)
    return np.stack([np.interp(s, cum, poly[:, 0]), np.interp(s, cum, poly[:, 1])], axis=1)


@dataclass
class Track:
    """A timed trajectory: dense (t, x, y, theta) with strictly increasing t."""

    t: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    th: list[float] = field(default_factory=list)

    @property
    def duration(self) -> float:
        return self.t[-1] if self.t else 0.0

    def _append(self, t: np.ndarray, x: np.ndarray, y: np.ndarray, th: np.ndarray) -> None:
        self.t.extend(t.tolist())
        self.x.extend(x.tolist())
        self.y.extend(y.tolist())
        self.th.extend(th.tolist())

    def start(self, p: Pt, heading: float) -> None:
        self._append(np.array([0.0]), np.array([p[0]]), np.array([p[1]]), np.array([heading]))

    def rotate_to(self, heading: float) -> None:
        """Turn in place by the shortest angle to ``heading``."""
        th0 = self.th[-1]
        d = (heading - th0 + np.pi) % (2 * np.pi) - np.pi
        if abs(d) < 1e-3:
            return
        n = max(2, int(abs(d) / 0.05))
        f = np.linspace(0, 1, n + 1)[1:]
        self._append(
            self.t[-1] + f * abs(d) / ROTATE_RATE,
            np.full(n, self.x[-1]),
            np.full(n, self.y[-1]),
            th0 + f * d,
        )

    def dwell(self, seconds: float) -> None:
        if seconds > 0:
            self._append(
                np.array([self.t[-1] + seconds]),
                np.array([self.x[-1]]),
                np.array([self.y[-1]]),
                np.array([self.th[-1]]),
            )

    def drive(self, poly: np.ndarray, cruise: float) -> None:
        """Drive along a polyline from standstill to standstill, rotating first to its heading."""
        dense = resample(poly, DS)
        if len(dense) < 3:
            return
        d = np.diff(dense, axis=0)
        seg_th = np.arctan2(d[:, 1], d[:, 0])
        self.rotate_to(float(seg_th[0]))
        th = np.unwrap(np.r_[seg_th[0], seg_th])
        th[0] = self.th[-1] + ((th[0] - self.th[-1] + np.pi) % (2 * np.pi) - np.pi)
        th = np.unwrap(th)
        # heading of each dense point: a short moving average of segment headings
        k = 7
        pad = np.r_[np.full(k, th[0]), th, np.full(k, th[-1])]
        th_s = np.convolve(pad, np.ones(2 * k + 1) / (2 * k + 1), mode="same")[k:-k]
        kappa = np.abs(np.gradient(th_s, DS))
        v = np.minimum(min(cruise, MAX_SPEED), TURN_RATE / np.maximum(kappa, 1e-6))
        v[0] = v[-1] = 0.0
        # bounded acceleration and braking: v_i² <= min_j (v_j² + 2 a ds |i - j|), j before/after i
        ramp = 2 * ACCEL * DS * np.arange(len(v))
        fwd = np.minimum.accumulate(v**2 - ramp) + ramp
        bwd = (np.minimum.accumulate((v**2 + ramp)[::-1]) - ramp[::-1])[::-1]
        v = np.sqrt(np.maximum(np.minimum(fwd, bwd), 0.0))
        seg = np.hypot(*np.diff(dense, axis=0).T)
        vm = np.maximum(0.5 * (v[:-1] + v[1:]), 0.02)
        t = self.t[-1] + np.r_[0.0, np.cumsum(seg / vm)]
        th_s = th_s - th_s[0] + self.th[-1]
        self._append(t[1:], dense[1:, 0], dense[1:, 1], th_s[1:])

    def sample(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """Pose, speed and turn rate at ``times`` (seconds from start)."""
        t = np.asarray(self.t)
        x = np.interp(times, t, self.x)
        y = np.interp(times, t, self.y)
        th = np.interp(times, t, self.th)
        h = 0.05
        xa, xb = np.interp(times - h, t, self.x), np.interp(times + h, t, self.x)
        ya, yb = np.interp(times - h, t, self.y), np.interp(times + h, t, self.y)
        tha, thb = np.interp(times - h, t, self.th), np.interp(times + h, t, self.th)
        speed = np.hypot(xb - xa, yb - ya) / (2 * h)
        turn = (thb - tha) / (2 * h)
        return {
            "t": times,
            "x": x,
            "y": y,
            "u": np.cos(th),
            "v": np.sin(th),
            "speed": speed,
            "turn": turn,
        }


def drive_waypoints(planner: Planner, track: Track, waypoints: Sequence[Pt], cruise: float) -> None:
    """Drive through via points without stopping: legs are planned, then joined and timed once."""
    pieces: list[np.ndarray] = []
    cur = (track.x[-1], track.y[-1])
    for wp in waypoints:
        leg = planner.route(cur, wp)
        pieces.append(leg if not pieces else leg[1:])
        cur = wp
    if pieces:
        track.drive(planner._smooth(np.vstack(pieces)), cruise)
