"""Random shopper trajectories (numpy, vectorized) for analytics tests and the bench.

Not the demo simulator (`worker.sim`): carts walk between random waypoints of a rectangular
store at walking speed, pause at some of them, and carry a grid of zones; options add
position noise, irregular sampling and gaps so every edge of the definitions gets exercised.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from backend.domain.spec import StoreSpec, Zone
from backend.domain.trajectory import POINT_SCHEMA

PALETTE = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)


@dataclass(frozen=True)
class GridStore:
    """A rectangular store cut into nx * ny rectangular zones, id = col + nx * row."""

    width_m: float = 30.0
    height_m: float = 20.0
    nx: int = 4
    ny: int = 4
    slug: str = "synthetic"

    def zone_of(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        col = np.clip(np.floor(x / (self.width_m / self.nx)), 0, self.nx - 1)
        row = np.clip(np.floor(y / (self.height_m / self.ny)), 0, self.ny - 1)
        return (col + self.nx * row).astype(np.int16)

    def spec(self) -> StoreSpec:
        """The store as a StoreSpec (zones as rectangles)."""
        zw, zh = self.width_m / self.nx, self.height_m / self.ny
        zones = []
        for row in range(self.ny):
            for col in range(self.nx):
                zid = col + self.nx * row
                x0, y0 = col * zw, row * zh
                zones.append(
                    Zone(
                        id=zid,
                        name=f"Zone {zid}",
                        department=f"Dept {zid % 5}",
                        color=PALETTE[zid % len(PALETTE)],
                        polygon=[(x0, y0), (x0 + zw, y0), (x0 + zw, y0 + zh), (x0, y0 + zh)],
                    )
                )
        return StoreSpec(
            slug=self.slug,
            name="Synthetic store",
            width_m=self.width_m,
            height_m=self.height_m,
            zones=zones,
        )


def _one_session(
    rng: np.random.Generator,
    store: GridStore,
    duration_s: float,
    fps: float,
    noise_m: float,
    jitter: float,
    gap_prob: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # Keyframes: arrive at waypoint k, stay pause_k, walk to k+1 at speed_k.
    n_wp = max(2, int(duration_s / 15) + 2)
    wp = rng.uniform([0.5, 0.5], [store.width_m - 0.5, store.height_m - 0.5], size=(n_wp, 2))
    pause = np.where(rng.random(n_wp) < 0.5, rng.exponential(20.0, n_wp), 0.0)
    speed = rng.uniform(0.5, 1.3, n_wp - 1)
    travel = np.linalg.norm(np.diff(wp, axis=0), axis=1) / speed
    seg = np.empty(2 * n_wp - 1)
    seg[0::2] = pause
    seg[1::2] = travel
    key_t = np.concatenate([[0.0], np.cumsum(seg)])
    key_xy = np.repeat(wp, 2, axis=0)
    n = max(2, int(duration_s * fps))
    dt = np.full(n, 1.0 / fps)
    if jitter > 0:
        dt *= rng.uniform(1 - jitter, 1 + jitter, n)
    if gap_prob > 0:
        dt[rng.random(n) < gap_prob] += rng.uniform(1.0, 6.0)
    t = np.concatenate([[0.0], np.cumsum(dt[1:])])
    route_t = t % key_t[-1]  # loop the route in the rare case the session outlasts it
    x = np.interp(route_t, key_t, key_xy[:, 0])
    y = np.interp(route_t, key_t, key_xy[:, 1])
    if noise_m > 0:
        x = x + rng.normal(0, noise_m, n)
        y = y + rng.normal(0, noise_m, n)
    x = np.clip(x, 0.0, store.width_m - 1e-3)
    y = np.clip(y, 0.0, store.height_m - 1e-3)
    return t, x, y


def synthetic_points(
    n_sessions: int,
    *,
    duration_s: float = 600.0,
    fps: float = 3.0,
    seed: int = 0,
    store: GridStore | None = None,
    sources: tuple[str, ...] = ("simulated",),
    start: datetime = datetime(2026, 3, 2, tzinfo=UTC),
    days: int = 7,
    noise_m: float = 0.0,
    jitter: float = 0.0,
    gap_prob: float = 0.0,
    prefix: str = "s",
) -> pa.Table:
    """A POINT_SCHEMA table of `n_sessions` random sessions starting within `days` from `start`."""
    store = store or GridStore()
    rng = np.random.default_rng(seed)
    parts = [
        _one_session(rng, store, duration_s, fps, noise_m, jitter, gap_prob)
        for _ in range(n_sessions)
    ]
    lens = np.array([len(p[0]) for p in parts])
    t = np.concatenate([p[0] for p in parts])
    x = np.concatenate([p[1] for p in parts]).astype(np.float32)
    y = np.concatenate([p[2] for p in parts]).astype(np.float32)
    sess = np.repeat(np.arange(n_sessions), lens)
    frame = np.concatenate([np.arange(n, dtype=np.int32) for n in lens])
    day = rng.integers(0, days, n_sessions)
    hour_s = rng.uniform(8 * 3600, 20 * 3600, n_sessions)
    start_us = int(start.timestamp() * 1e6) + ((day * 86400 + hour_s) * 1e6).astype(np.int64)
    ts_us = start_us[sess] + (t * 1e6).astype(np.int64)
    # Heading from the motion direction; a standing cart keeps a default heading.
    dx = np.gradient(x.astype(np.float64))
    dy = np.gradient(y.astype(np.float64))
    norm = np.hypot(dx, dy)
    u = np.where(norm > 1e-9, dx / np.maximum(norm, 1e-12), 1.0).astype(np.float32)
    v = np.where(norm > 1e-9, dy / np.maximum(norm, 1e-12), 0.0).astype(np.float32)
    names = np.array([f"{prefix}{i:05d}" for i in range(n_sessions)], dtype=object)
    src_names = np.array(sources, dtype=object)
    src_idx = (np.arange(n_sessions) % len(sources)).astype(np.int32)
    zone = store.zone_of(x.astype(np.float64), y.astype(np.float64))
    cols = {
        "session_id": pa.DictionaryArray.from_arrays(pa.array(sess.astype(np.int32)), names),
        "store_id": pa.array(np.full(len(t), store.slug, dtype=object)),
        "frame_index": pa.array(frame),
        "t": pa.array(t),
        "ts": pa.array(ts_us, type=pa.timestamp("us", tz="UTC")),
        "x": pa.array(x),
        "y": pa.array(y),
        "u": pa.array(u),
        "v": pa.array(v),
        "heading_deg": pa.array(np.degrees(np.arctan2(v, u)).astype(np.float32)),
        "zone_id": pa.array(zone),
        "zone_confidence": pa.array(np.ones(len(t), dtype=np.float32)),
        "position_sigma_m": pa.array(np.full(len(t), noise_m, dtype=np.float32)),
        "source": pa.DictionaryArray.from_arrays(pa.array(src_idx[sess]), src_names),
    }
    return pa.table(cols).cast(POINT_SCHEMA)


def write_sessions(table: pa.Table, directory: Path) -> list[tuple[Path, str]]:
    """Write one Parquet file per session (as the worker does); returns (path, session_id) pairs."""
    directory.mkdir(parents=True, exist_ok=True)
    sid = table.column("session_id").combine_chunks()
    # Sessions are contiguous in synthetic tables: cut at the boundaries instead of filtering.
    values = sid.to_numpy(zero_copy_only=False)
    cuts = np.flatnonzero(values[1:] != values[:-1]) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [len(values)]])
    out = []
    for a, b in zip(starts, ends, strict=True):
        name = str(values[a])
        path = directory / f"{name}.parquet"
        pq.write_table(table.slice(int(a), int(b - a)), path, compression="zstd")
        out.append((path, name))
    return out
