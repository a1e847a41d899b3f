"""Placing checked pieces on the floor plan without poses: the worker's side.

The plan's scorer, the pose search and the chaining rules are ``backend.domain.planfit`` (the API
scores an admin's correction and chains from it with the same code) and are re-exported here. This
module adds what needs the depth frames: ``scan_points``, where the horizon row's depth rays end on
the floor, in the piece's frame.

Where a piece may be is limited by what is known without poses: a mapping trip starts at the
entrance, and the next piece of the same run starts close to where the previous one ended (the cart
cannot travel far during the seconds of a break). A piece with neither is searched over the whole
free floor. A piece is placed only when its best pose is good and clearly better than any other pose
more than a metre away (look-alike aisles); otherwise it waits for the admin's points
(``place_by_points``).
"""

from __future__ import annotations

import numpy as np

from backend.domain.placement import Piece, Placement, fit_points
from backend.domain.planfit import (
    CART_MARGIN_M,
    CELL_M,
    CLIP_M,
    MAX_BLOCKED,
    MAX_SCAN_M,
    MIN_MARGIN,
    PlanGrids,
    accepted,
    chain_search,
    score_pose,
    search,
)
from worker.mapping.camera import Intrinsics


def scan_points(
    piece_xy: np.ndarray, piece_uv: np.ndarray, depths: list[np.ndarray | None], cam: Intrinsics
) -> np.ndarray:
    """Floor points where the horizon row's depth rays end, in the piece's frame (M, 2)."""
    pts = []
    for (x, y), (u, v), dm in zip(piece_xy, piece_uv, depths, strict=True):
        if dm is None:
            continue
        h, w = dm.shape
        r0 = round(cam.cy * h / cam.height)
        row = np.median(dm[max(0, r0 - 2) : r0 + 3], axis=0)
        cols = np.arange(w // 32 // 2, w, max(1, w // 32))
        d = row[cols]
        xn = (cols + 0.5 - w / 2.0) / (cam.f * w / cam.width)
        ok = (d > 0.3) & (d < 15.0)
        d, xn = d[ok], xn[ok]
        fx, fy = u * d, v * d
        rx, ry = v * d * xn, -u * d * xn  # camera right is (v, -u) in a top view
        pts.append(np.c_[x + fx + rx, y + fy + ry])
    return np.vstack(pts) if pts else np.zeros((0, 2))


def place_by_points(
    piece: Piece, pairs: list[tuple[int, float, float]], g: PlanGrids | None = None
) -> Placement:
    """The admin's fit (`backend.domain.placement.fit_points`), scored on the plan's grid."""
    pl = fit_points(piece, pairs)
    if g is not None:
        W = pl.apply(piece.xy, piece.uv)[0]
        pl.blocked_frac = float(
            g.lookup(g.blocked.astype(np.float32), W[:, 0], W[:, 1], 1.0).mean()
        )
    return pl


__all__ = [
    "CART_MARGIN_M", "CELL_M", "CLIP_M", "MAX_BLOCKED", "MAX_SCAN_M", "MIN_MARGIN", "Piece",
    "Placement", "PlanGrids", "accepted", "chain_search", "place_by_points", "scan_points",
    "score_pose", "search",
]  # fmt: skip
