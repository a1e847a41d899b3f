"""Pure-numpy geometry over a StoreSpec: free space, obstacle distance, rasters (zones: domain).

Anyone may import this (localization smoother, analytics, tests): it needs only numpy
and the StoreSpec contract. Free space, edge distance and ``Grid`` are ``backend.domain.floor``
(the API scores mapped pieces with them too) and zone membership is ``backend.domain.zones``, both
re-exported here; ``zone_grid`` samples zones at cell centres. Grids are
indexed ``[iy, ix]`` with ``iy = floor(y / cell)`` and ``ix = floor(x / cell)``, i.e. row 0 is
the bottom of the store (y = 0), unlike images.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from backend.domain.floor import Grid as Grid
from backend.domain.floor import blocked as blocked
from backend.domain.floor import distance_to_polygon_edges as distance_to_polygon_edges
from backend.domain.spec import StoreSpec
from backend.domain.zones import points_in_polygon as points_in_polygon
from backend.domain.zones import zone_of as zone_of

Poly = Sequence[tuple[float, float]]


def is_free(spec: StoreSpec, x: float, y: float, margin_m: float = 0.0) -> bool:
    """Whether one point is on the floor and not inside (or within margin of) an obstacle."""
    return not bool(blocked(spec, np.array([x]), np.array([y]), margin_m)[0])


def occupancy_grid(spec: StoreSpec, cell_m: float = 0.1, margin_m: float = 0.0) -> np.ndarray:
    """Bool raster (True = blocked) sampled at cell centres; see the module doc for indexing."""
    grid = Grid.for_spec(spec, cell_m)
    gx, gy = grid.centres()
    return blocked(spec, gx, gy, margin_m)


def zone_grid(spec: StoreSpec, cell_m: float = 0.1) -> np.ndarray:
    """int16 raster of zone ids (-1 outside every zone), sampled at cell centres."""
    grid = Grid.for_spec(spec, cell_m)
    gx, gy = grid.centres()
    return zone_of(spec, gx, gy)


def segment_is_free(
    spec_grid: np.ndarray, grid: Grid, a: tuple[float, float], b: tuple[float, float]
) -> bool:
    """Whether the straight segment a-b crosses only free cells of a (precomputed) blocked grid."""
    length = float(np.hypot(b[0] - a[0], b[1] - a[1]))
    n = max(2, int(np.ceil(length / (grid.cell_m * 0.5))) + 1)
    s = np.linspace(0.0, 1.0, n)
    iy, ix = grid.index(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]))
    return not bool(spec_grid[iy, ix].any())
