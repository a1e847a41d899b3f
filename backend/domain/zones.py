"""Zone lookup: which store zone a floor point lies in (the one rule for truth and predictions).

The rule is the exact polygon test on the zone polygons of the StoreSpec, never a raster:

* even-odd crossing test with half-open edges, so a point on a border shared by two zones
  belongs to exactly one of them (for an axis-aligned rectangle ``x0 <= x < x1`` and
  ``y0 <= y < y1``: left and bottom borders are in, right and top borders are out);
* where zones overlap the lowest zone id wins; a point outside every zone gets ``-1``
  ("no zone"; analytics leave such frames out of dwell, see ``backend.domain.dwell``).

Ground truth (``worker.sim``), predictions (``worker.localize``: ``Localizer.smooth`` relabels the
smoothed position with it) and the analytics tests all call ``zone_of`` / ``zone_of_points``, so
dwell error compares like with like. Zone rasters are speed devices, not labels: the renderer's
floor colours and ``worker.sim.geometry.zone_grid`` sample this function at cell centres; the
smoother's state space (``worker.localize.geometry.rasterize``) counts every cell a polygon
touches and fills cells outside all zones with the nearest zone, so every cell has a class.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from backend.domain.spec import StoreSpec

Poly = Sequence[tuple[float, float]]
NO_ZONE = -1


def points_in_polygon(xs: np.ndarray, ys: np.ndarray, polygon: Poly) -> np.ndarray:
    """Even-odd rule (half-open edges) for many points against one polygon."""
    xs = np.asarray(xs, dtype=np.float64)
    ys = np.asarray(ys, dtype=np.float64)
    pts = np.asarray(polygon, dtype=np.float64)
    out = np.zeros(xs.shape, dtype=bool)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    # Bounding-box prefilter: a point outside it crosses an even number of edges anyway.
    sel = (xs >= lo[0]) & (xs <= hi[0]) & (ys >= lo[1]) & (ys <= hi[1])
    if not sel.any():
        return out
    px, py = xs[sel], ys[sel]
    inside = np.zeros(px.shape, dtype=bool)
    n = len(pts)
    for i in range(n):
        x0, y0 = pts[i]
        x1, y1 = pts[(i + 1) % n]
        if y0 == y1:
            continue
        crosses = (y0 > py) != (y1 > py)
        xint = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (px < xint)
    out[sel] = inside
    return out


def zone_of(spec: StoreSpec, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """int16 zone id of each point (lowest id among the zones containing it), -1 outside all."""
    xs = np.asarray(xs, dtype=np.float64)
    ys = np.asarray(ys, dtype=np.float64)
    out = np.full(xs.shape, NO_ZONE, dtype=np.int16)
    for z in sorted(spec.zones, key=lambda z: z.id):
        free = out < 0
        if not free.any():
            break
        hit = free & points_in_polygon(xs, ys, z.polygon)
        out[hit] = z.id
    return out


def zone_of_points(spec: StoreSpec, xy: np.ndarray) -> np.ndarray:
    """``zone_of`` for an ``[N, 2]`` array of (x, y) points."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    return zone_of(spec, xy[:, 0], xy[:, 1])
