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
    spec: StoreSpec,
    test: Frames,
    heading_tol_deg: float = 20.0,
    probe_m: float = 1.6,
    inside_m: float = 1.0,
) -> np.ndarray:
    """Frames driven along an aisle between its shelves: inside an aisle zone, heading within
    ``heading_tol_deg`` of the zone's long axis, and a shelf within ``probe_m`` on both sides,
    also ``inside_m`` ahead and behind (the turns at the aisle's ends, where every route bends
    towards the next aisle, are not aisle passes)."""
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
    ax, ay = axis[zc, 0], axis[zc, 1]
    between = np.ones(len(x), bool)
    for s_m in (-inside_m, 0.0, inside_m):
        cx, cy = x + s_m * ax, y + s_m * ay
        left = np.zeros(len(x), bool)
        right = np.zeros(len(x), bool)
        for r in np.arange(0.25, probe_m + 1e-9, 0.25):
            left |= geometry.blocked(spec, cx + r * px, cy + r * py)
            right |= geometry.blocked(spec, cx - r * px, cy - r * py)
        between &= left & right
    return inz & aisle[zc] & along & between


def planned_frames(preset: str, layout: str, seed: int, split: str) -> dict[str, np.ndarray]:
    """The frames `generate` would write for a split (poses and run ids only, nothing rendered)."""
    from worker.sim import generate as g
    from worker.sim.paths import Planner
    from worker.sim.routes import tours_for
    from worker.sim.store import build_store

    pr = g.PRESETS[preset]
    spec, _desc = build_store(layout, seed)
    planner = Planner(spec, clearance_m=g.TOUR_CLEARANCE_M, smooth_margin_m=0.3)
    runs = g._runs(planner, spec, pr, seed, split, tours_for(layout, seed))
    target = pr.train_frames if split == "train" else pr.test_frames
    counts = g._allocate([tr.duration for _r, tr in runs], target)
    plans = [
        (rid, tr, (np.arange(n) + 0.5) * (tr.duration / n))
        for (rid, tr), n in zip(runs, counts, strict=True)
    ]
    plans += g._trips(spec, pr, seed, split)
    cols: dict[str, list[np.ndarray]] = {
        k: [] for k in ("x", "y", "u", "v", "run_id", "frame_in_run")
    }
    for rid, tr, times in plans:
        smp = tr.sample(times)
        for k in "xyuv":
            cols[k].append(smp[k])
        cols["run_id"].append(np.array([rid] * len(times)))
        cols["frame_in_run"].append(np.arange(len(times)))
    return {k: np.concatenate(v) for k, v in cols.items()}


def report(preset: str, layout: str, seed: int = 7) -> dict[str, float]:
    """Retrace figures of a store's planned splits: held-out tours and trips against the
    training tours and against all training runs (tours and mapping trips)."""
    from worker.sim.store import build_store

    spec, _desc = build_store(layout, seed)
    train = planned_frames(preset, layout, seed, "train")
    test = planned_frames(preset, layout, seed, "test")
    tours = {
        k: v[np.char.startswith(train["run_id"].astype(str), "train-")] for k, v in train.items()
    }
    d_all = retrace_distances(train, test)
    d_tours = retrace_distances(tours, test)
    passes = aisle_pass_mask(spec, test)
    is_trip = np.char.find(test["run_id"].astype(str), "trip") >= 0
    out: dict[str, float] = {}
    for name, sel in (("tours", ~is_trip), ("trips", is_trip)):
        m = passes & sel
        if not sel.any():
            continue
        out[f"{name}_aisle_frames"] = float(m.sum())
        if m.any():
            out[f"{name}_aisle_min_vs_tours_m"] = float(d_tours[m].min())
            out[f"{name}_aisle_min_vs_all_m"] = float(d_all[m].min())
        out[f"{name}_within_0.3_vs_tours_pct"] = float(100 * np.mean(d_tours[sel] < 0.3))
        out[f"{name}_within_0.3_vs_all_pct"] = float(100 * np.mean(d_all[sel] < 0.3))
    return out


if __name__ == "__main__":  # python -m worker.sim.splits PRESET LAYOUT [SEED]
    import json
    import sys

    args = sys.argv[1:]
    print(json.dumps(report(args[0], args[1], int(args[2]) if len(args) > 2 else 7), indent=1))
