"""Placing checked pieces on the floor plan without poses.

A piece (metric 2D path from SfM + depth scale) is placed by a rigid transform (rotation, translation;
the scale comes from depth). The search is scored by what the store's plan says:

* the cart's path must stay in free space (carts cannot pass through gondolas): share of keyframes
  inside an obstacle grown by ``CART_MARGIN_M``;
* the depth channel's horizon row, turned into points on the floor, must end on the plan's tall
  obstacles (shelves, walls): mean distance of those points to the nearest tall obstacle, clipped.

Where a piece may be is limited by what is known without poses: a mapping trip starts at the
entrance, and the next piece of the same run starts close to where the previous one ended (the cart
cannot travel far during the seconds of a break). A piece with neither is searched over the whole
free floor. A piece is placed only when its best pose is good and clearly better than any other pose
more than a metre away (look-alike aisles); otherwise it waits for the admin's points
(``place_by_points``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from backend.domain.placement import Piece, Placement, fit_points
from backend.domain.spec import StoreSpec
from worker.mapping.camera import Intrinsics
from worker.sim import geometry

CELL_M = 0.05
CART_MARGIN_M = 0.2
CLIP_M = 0.5
MAX_BLOCKED = 0.03
MAX_SCAN_M = 0.22
MIN_MARGIN = 0.04  # cost gap to the best pose more than a metre away


@dataclass
class PlanGrids:
    grid: geometry.Grid
    blocked: np.ndarray  # [iy, ix] obstacle grown by the cart margin (or off the plan)
    dist: np.ndarray  # [iy, ix] metres to the nearest tall obstacle edge

    @classmethod
    def for_spec(cls, spec: StoreSpec, camera_height_m: float = 1.0) -> PlanGrids:
        grid = geometry.Grid.for_spec(spec, CELL_M)
        gx, gy = grid.centres()
        blocked = geometry.blocked(spec, gx, gy, CART_MARGIN_M)
        tall = spec.model_copy(
            update={"obstacles": [o for o in spec.obstacles if o.height_m > camera_height_m + 0.05]}
        )
        occ = geometry.blocked(tall, gx, gy, 0.0)
        dist = (distance_transform_edt(~occ) + distance_transform_edt(occ)) * CELL_M
        return cls(grid, blocked, dist.astype(np.float32))

    def lookup(self, a: np.ndarray, xs: np.ndarray, ys: np.ndarray, outside: float) -> np.ndarray:
        ny, nx = a.shape
        ix = np.floor(xs / CELL_M).astype(np.int64)
        iy = np.floor(ys / CELL_M).astype(np.int64)
        ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        out = np.full(xs.shape, outside, np.float32)
        out[ok] = a[iy[ok], ix[ok]]
        return out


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


def _rot(th: float) -> np.ndarray:
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, -s], [s, c]])


def _costs(
    g: PlanGrids, P: np.ndarray, S: np.ndarray, tx: np.ndarray, ty: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    bx = P[None, :, 0] + tx[:, None]
    by = P[None, :, 1] + ty[:, None]
    blk = g.lookup(g.blocked.astype(np.float32), bx, by, 1.0).mean(1)
    if len(S):
        sx = S[None, :, 0] + tx[:, None]
        sy = S[None, :, 1] + ty[:, None]
        sc = np.minimum(g.lookup(g.dist, sx, sy, CLIP_M), CLIP_M).mean(1)
    else:
        sc = np.zeros_like(blk)
    return 2.0 * blk + sc, blk, sc


def _sub(a: np.ndarray, n: int) -> np.ndarray:
    return a if len(a) <= n else a[np.linspace(0, len(a) - 1, n).astype(np.int64)]


def search(
    g: PlanGrids,
    xy: np.ndarray,
    scan: np.ndarray,
    anchor: tuple[float, float] | None,
    radius: float,
    method: str,
    heading: tuple[float, float] | None = None,
    uv0: np.ndarray | None = None,
) -> Placement:
    """Best rigid pose of a piece: its first keyframe within ``radius`` of ``anchor`` (or anywhere).

    ``heading`` = (angle, tolerance) in radians, with ``uv0`` the piece's first heading in its own
    frame: only turns that put that heading within the tolerance of the angle are tried (a cart
    cannot turn far in the seconds between two pieces of one run)."""
    Pc, Sc = _sub(xy, 60), _sub(scan, 300)
    if anchor is not None:
        step = 0.1 if radius <= 1.5 else 0.2
        r = np.arange(-radius, radius + 1e-9, step)
        dx, dy = np.meshgrid(r, r)
        keep = dx**2 + dy**2 <= radius**2
        ox, oy = dx[keep] + anchor[0], dy[keep] + anchor[1]
    else:
        gx, gy = g.grid.centres()
        step = 0.4
        k = max(1, round(step / CELL_M))
        sel = ~g.blocked[::k, ::k]
        ox, oy = gx[::k, ::k][sel], gy[::k, ::k][sel]
    thetas = np.radians(np.arange(0.0, 360.0, 3.0))
    if heading is not None and uv0 is not None and heading[1] < np.pi:
        h0 = float(np.arctan2(uv0[1], uv0[0]))
        d = np.angle(np.exp(1j * (thetas + h0 - heading[0])))
        thetas = thetas[np.abs(d) <= heading[1]]
    best_per_theta = []
    for th in thetas:
        R = _rot(th)
        P, S = Pc @ R.T, Sc @ R.T
        tx, ty = ox - P[0, 0], oy - P[0, 1]
        cost, _b, _s = _costs(g, P, S, tx, ty)
        order = np.argsort(cost)[:3]
        for i in order:
            best_per_theta.append((float(cost[i]), float(th), float(tx[i]), float(ty[i])))
    best_per_theta.sort()
    # refine the best few coarse poses
    refined = []
    for c0, th0, tx0, ty0 in best_per_theta[:4]:
        fine_th = th0 + np.radians(np.arange(-3.0, 3.01, 0.5))
        rr = np.arange(-0.25, 0.251, 0.05)
        dx, dy = np.meshgrid(rr, rr)
        best = (c0, th0, tx0, ty0)
        P0, S0 = _sub(xy, 200), _sub(scan, 1500)
        for th in fine_th:
            R = _rot(th)
            P, S = P0 @ R.T, S0 @ R.T
            # keep the same first-keyframe position while turning, then shift
            first = _rot(th0) @ xy[0] + np.array([tx0, ty0])
            tx = first[0] - P[0, 0] + dx.ravel()
            ty = first[1] - P[0, 1] + dy.ravel()
            cost, _b, _s = _costs(g, P, S, tx, ty)
            i = int(np.argmin(cost))
            if cost[i] < best[0]:
                best = (float(cost[i]), float(th), float(tx[i]), float(ty[i]))
        refined.append(best)
    refined.sort()
    c1, th1, tx1, ty1 = refined[0]
    R1, t1 = _rot(th1), np.array([tx1, ty1])
    W1 = xy @ R1.T + t1
    c_blk, b1, s1 = _costs(
        g, _sub(xy, 200) @ R1.T, _sub(scan, 1500) @ R1.T, np.array([tx1]), np.array([ty1])
    )
    # the best pose whose path is more than a metre away from the best one
    margin = float("inf")
    for c, th, tx, ty in best_per_theta:
        W = xy @ _rot(th).T + np.array([tx, ty])
        if np.mean(np.linalg.norm(W - W1, axis=1)) > 1.0:
            margin = c - c1
            break
    return Placement(R1, t1, method, float(c_blk[0]), float(b1[0]), float(s1[0]), margin)


def accepted(p: Placement) -> bool:
    return p.blocked_frac <= MAX_BLOCKED and p.scan_m <= MAX_SCAN_M and p.margin >= MIN_MARGIN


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
