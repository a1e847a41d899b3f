"""The store floor as numbers: free space, distance to obstacle edges, and rasters over the plan.

Pure numpy over the ``StoreSpec`` contract, shared by the worker (simulator, smoother, mapping)
and the API (scoring an admin's placement of a mapped piece on the plan). Grids are indexed
``[iy, ix]`` with ``iy = floor(y / cell)`` and ``ix = floor(x / cell)``: row 0 is the bottom of
the store (y = 0), unlike images.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from backend.domain.spec import StoreSpec
from backend.domain.zones import points_in_polygon

Poly = Sequence[tuple[float, float]]


def distance_to_polygon_edges(xs: np.ndarray, ys: np.ndarray, polygon: Poly) -> np.ndarray:
    """Euclidean distance from each point to the polygon's boundary."""
    xs = np.asarray(xs, dtype=np.float64)
    ys = np.asarray(ys, dtype=np.float64)
    pts = np.asarray(polygon, dtype=np.float64)
    best = np.full(xs.shape, np.inf)
    n = len(pts)
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        e = b - a
        ee = float(e @ e) or 1e-12
        s = np.clip(((xs - a[0]) * e[0] + (ys - a[1]) * e[1]) / ee, 0.0, 1.0)
        d = np.hypot(xs - (a[0] + s * e[0]), ys - (a[1] + s * e[1]))
        np.minimum(best, d, out=best)
    return best


def blocked(spec: StoreSpec, xs: np.ndarray, ys: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
    """True where a point is inside an obstacle, within ``margin_m`` of one, or off the plan."""
    shape = np.shape(xs)
    xs = np.asarray(xs, dtype=np.float64).ravel()
    ys = np.asarray(ys, dtype=np.float64).ravel()
    out = (xs < margin_m) | (ys < margin_m) | (xs > spec.width_m - margin_m)
    out |= ys > spec.height_m - margin_m
    for ob in spec.obstacles:
        out |= points_in_polygon(xs, ys, ob.polygon)
        if margin_m > 0:
            pts = np.asarray(ob.polygon)
            lo, hi = pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m
            near = (xs >= lo[0]) & (xs <= hi[0]) & (ys >= lo[1]) & (ys <= hi[1]) & ~out
            if near.any():
                d = distance_to_polygon_edges(xs[near], ys[near], ob.polygon)
                idx = np.flatnonzero(near)
                out[idx[d < margin_m]] = True
    return out.reshape(shape)


@dataclass(frozen=True)
class Grid:
    """A raster over the store floor: ``array[iy, ix]`` covers x in [ix*cell, (ix+1)*cell)."""

    cell_m: float
    nx: int
    ny: int

    @classmethod
    def for_spec(cls, spec: StoreSpec, cell_m: float) -> Grid:
        return cls(
            cell_m, int(np.ceil(spec.width_m / cell_m)), int(np.ceil(spec.height_m / cell_m))
        )

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Metre coordinates of every cell centre, each shaped (ny, nx)."""
        xs = (np.arange(self.nx) + 0.5) * self.cell_m
        ys = (np.arange(self.ny) + 0.5) * self.cell_m
        gx, gy = np.meshgrid(xs, ys)
        return gx, gy

    def index(self, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(iy, ix) of points, clipped to the grid."""
        ix = np.clip(np.floor(np.asarray(xs) / self.cell_m).astype(np.int64), 0, self.nx - 1)
        iy = np.clip(np.floor(np.asarray(ys) / self.cell_m).astype(np.int64), 0, self.ny - 1)
        return iy, ix
