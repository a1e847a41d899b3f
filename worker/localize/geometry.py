"""Free-space and zone grids rasterized from a StoreSpec (the smoother's state space).

The zone raster is the smoother's state space, not a zone label: it counts every cell a zone
polygon touches (cv2.fillPoly, conservative at borders) and gives free cells outside all zones
their nearest zone, so every cell has a class. Reported zones come from the exact rule in
``backend.domain.zones`` (re-exported here as ``zone_of_points``; ``Localizer.smooth`` relabels
with it), the same function that labels the ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from backend.domain.spec import StoreSpec
from backend.domain.zones import zone_of_points as zone_of_points

_SHIFT = 4  # fixed-point bits for cv2.fillPoly, so polygon corners keep sub-cell precision


@dataclass(frozen=True)
class StoreGrid:
    """Cells of `res` metres; row iy covers y in [iy*res, (iy+1)*res), col ix covers x likewise."""

    res: float
    free: np.ndarray  # bool [ny, nx]; False inside obstacles
    zone: (
        np.ndarray
    )  # int16 [ny, nx]; zone id of each cell (free cells outside zones: nearest zone)
    n_zones: int

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.free.shape[0]), int(self.free.shape[1]))

    def centers(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates (x [ny, nx], y [ny, nx]) in metres."""
        ny, nx = self.shape
        xs = (np.arange(nx) + 0.5) * self.res
        ys = (np.arange(ny) + 0.5) * self.res
        gx, gy = np.meshgrid(xs, ys)
        return gx.astype(np.float32), gy.astype(np.float32)

    def cell_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row and column indices of points [N, 2], clipped to the grid."""
        ny, nx = self.shape
        ix = np.clip((xy[:, 0] / self.res).astype(np.int64), 0, nx - 1)
        iy = np.clip((xy[:, 1] / self.res).astype(np.int64), 0, ny - 1)
        return iy, ix

    def is_free(self, xy: np.ndarray) -> np.ndarray:
        iy, ix = self.cell_of(xy)
        return self.free[iy, ix]

    def zone_at(self, xy: np.ndarray) -> np.ndarray:
        iy, ix = self.cell_of(xy)
        return self.zone[iy, ix]

    def snap_to_free(self, xy: np.ndarray) -> np.ndarray:
        """Move points that fall in blocked cells to the nearest free cell centre."""
        out = np.array(xy, dtype=np.float64, copy=True)
        bad = ~self.is_free(out)
        if bad.any():
            _, (ry, rx) = ndimage.distance_transform_edt(~self.free, return_indices=True)
            iy, ix = self.cell_of(out[bad])
            out[bad, 0] = (rx[iy, ix] + 0.5) * self.res
            out[bad, 1] = (ry[iy, ix] + 0.5) * self.res
        return out


def _fill(mask: np.ndarray, polygon: list[tuple[float, float]], res: float, value: int) -> None:
    # Pixel (col, row) has its centre at ((col+0.5)*res, (row+0.5)*res) metres.
    pts = (np.asarray(polygon, dtype=np.float64) / res - 0.5) * (1 << _SHIFT)
    cv2.fillPoly(mask, [np.round(pts).astype(np.int32)], value, lineType=cv2.LINE_8, shift=_SHIFT)


def rasterize(store: StoreSpec, res: float = 0.5) -> StoreGrid:
    """Free-space and zone grids of a store; polygon borders count as blocked (conservative)."""
    nx = max(1, int(np.ceil(store.width_m / res)))
    ny = max(1, int(np.ceil(store.height_m / res)))
    blocked = np.zeros((ny, nx), np.uint8)
    for ob in store.obstacles:
        _fill(blocked, list(ob.polygon), res, 1)
    zone = np.full((ny, nx), -1, np.int16)
    for z in sorted(store.zones, key=lambda z: z.id):
        m = np.zeros((ny, nx), np.uint8)
        _fill(m, list(z.polygon), res, 1)
        zone[(m > 0) & (zone < 0)] = z.id
    free = blocked == 0
    if not free.any():
        raise ValueError("store has no free floor space")
    if (zone >= 0).any():
        _, (ry, rx) = ndimage.distance_transform_edt(zone < 0, return_indices=True)
        zone = zone[ry, rx]
    else:
        zone[:] = 0
    return StoreGrid(res=res, free=free, zone=zone.astype(np.int16), n_zones=len(store.zones))


def inside_obstacle(store: StoreSpec, xy: np.ndarray) -> np.ndarray:
    """True where a point lies strictly inside an obstacle polygon (exact test)."""
    out = np.zeros(len(xy), bool)
    for ob in store.obstacles:
        poly = np.asarray(ob.polygon, np.float32).reshape(-1, 1, 2)
        for i, (x, y) in enumerate(xy):
            if not out[i] and cv2.pointPolygonTest(poly, (float(x), float(y)), False) > 0:
                out[i] = True
    return out
