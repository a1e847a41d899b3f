"""How far held-out frames are from the training passes: a check that test runs do not retrace them.

A test frame "retraces" training when a training pass went through the same spot in the same
direction: then the test frame sees nearly the same pictures as a training frame and a localizer
can look up the answer instead of generalizing. `retrace_distances` measures, per test frame, the
distance to the nearest training path (the polyline through each training run's frames) among the
pieces driven in a similar heading; `aisle_pass_mask` picks the frames driven along an aisle
between its shelves, where the split promises >= 0.3 m.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from backend.domain.spec import StoreSpec
from worker.sim import geometry

Frames = Mapping[str, np.ndarray]  # x, y, u, v, run_id, frame_in_run (e.g. a frames.parquet table)


def _segments(train: Frames) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start points (M, 2), end points (M, 2) and unit headings (M, 2) of every training piece."""
    run = np.asarray(train["run_id"])
    k = np.asarray(train["frame_in_run"])
    order = np.lexsort((k, run))
    x, y = np.asarray(train["x"], float)[order], np.asarray(train["y"], float)[order]
    u, v = np.asarray(train["u"], float)[order], np.asarray(train["v"], float)[order]
    run = run[order]
    same = run[1:] == run[:-1]
    a = np.stack([x[:-1], y[:-1]], 1)[same]
    b = np.stack([x[1:], y[1:]], 1)[same]
    h = np.stack([u[:-1] + u[1:], v[:-1] + v[1:]], 1)[same]
    # lone frames (a run of one frame) as zero-length pieces
    singles = np.ones(len(x), bool)
    singles[1:][same] = False
    singles[:-1][same] = False
    a = np.vstack([a, np.stack([x, y], 1)[singles]])
    b = np.vstack([b, np.stack([x, y], 1)[singles]])
    h = np.vstack([h, np.stack([u, v], 1)[singles]])
    h /= np.maximum(np.hypot(h[:, 0], h[:, 1]), 1e-9)[:, None]
    return a, b, h


def retrace_distances(
    train: Frames, test: Frames, heading_tol_deg: float = 30.0, chunk: int = 256
) -> np.ndarray:
    """Per test frame: metres to the nearest training path piece driven within ``heading_tol_deg``
    of the test frame's heading (inf when no training piece has a similar heading)."""
    a, b, h = _segments(train)
    tx, ty = np.asarray(test["x"], float), np.asarray(test["y"], float)
    tu, tv = np.asarray(test["u"], float), np.asarray(test["v"], float)
    cos_tol = np.cos(np.radians(heading_tol_deg))
    e = b - a
    ee = np.maximum((e**2).sum(1), 1e-12)
    out = np.full(len(tx), np.inf)
    for s in range(0, len(tx), chunk):
        px, py = tx[s : s + chunk, None], ty[s : s + chunk, None]
        t = np.clip(((px - a[:, 0]) * e[:, 0] + (py - a[:, 1]) * e[:, 1]) / ee, 0.0, 1.0)
        d = np.hypot(px - (a[:, 0] + t * e[:, 0]), py - (a[:, 1] + t * e[:, 1]))
        similar = (tu[s : s + chunk, None] * h[:, 0] + tv[s : s + chunk, None] * h[:, 1]) >= cos_tol
        d = np.where(similar, d, np.inf)
        out[s : s + chunk] = d.min(axis=1) if d.shape[1] else np.inf
    return out


def min_retrace_distance(
    train: Frames, test: Frames, mask: np.ndarray | None = None, heading_tol_deg: float = 30.0
) -> float:
    """The smallest `retrace_distances` over the test frames selected by ``mask`` (all if None)."""
    d = retrace_distances(train, test, heading_tol_deg)
    if mask is not None:
        d = d[np.asarray(mask, bool)]
    return float(d.min()) if len(d) else float("inf")


def aisle_pass_mask(
    spec: StoreSpec, test: Frames, heading_tol_deg: float = 20.0, probe_m: float = 1.6
) -> np.ndarray:
    """Frames driven along an aisle between its shelves: inside an aisle zone, heading within
    ``heading_tol_deg`` of the zone's long axis, and a shelf within ``probe_m`` on both sides."""
    x, y = np.asarray(test["x"], float), np.asarray(test["y"], float)
    u, v = np.asarray(test["u"], float), np.asarray(test["v"], float)
    zone = geometry.zone_of(spec, x, y)
    axis = np.zeros((len(spec.zones), 2))
    aisle = np.zeros(len(spec.zones), bool)
    for z in spec.zones:
        p = np.asarray(z.polygon)
        span = p.max(0) - p.min(0)
        axis[z.id] = (0.0, 1.0) if span[1] >= span[0] else (1.0, 0.0)
        aisle[z.id] = z.name.lower().startswith("aisle")
    inz = zone >= 0
    zc = np.where(inz, zone, 0)
    along = np.abs(u * axis[zc, 0] + v * axis[zc, 1]) >= np.cos(np.radians(heading_tol_deg))
    px, py = axis[zc, 1], axis[zc, 0]  # perpendicular to the aisle axis
    left = np.zeros(len(x), bool)
    right = np.zeros(len(x), bool)
    for r in np.arange(0.25, probe_m + 1e-9, 0.25):
        left |= geometry.blocked(spec, x + r * px, y + r * py)
        right |= geometry.blocked(spec, x - r * px, y - r * py)
    return inz & aisle[zc] & along & left & right
