"""How well a mapped piece fits the floor plan, the search for its best pose, and chaining.

A piece (a metric 2D path from SfM + depth scale, in its own frame) is placed by a rigid transform
(rotation, translation; the scale comes from depth). A pose is scored by what the store's plan
says:

* the cart's path must stay in free space (carts cannot pass through gondolas): share of keyframes
  inside an obstacle grown by ``CART_MARGIN_M``;
* the depth channel's horizon row, turned into points on the floor (the piece's *scan*), must end
  on the plan's tall obstacles (shelves, walls): mean distance of those points to the nearest tall
  obstacle, clipped.

``cost = 2 x blocked share + scan distance``. A pose is accepted when it is good and clearly
better than any other pose more than a metre away (look-alike aisles).

Shared by the worker, which searches every piece of a new mapping video (`worker/mapping/`), and
the API, which scores an admin's correction on the spot and searches again, chained from a piece
the admin placed, the pieces of its run, later and earlier, that were waiting (`rechain_after`).
Numpy and scipy only.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.ndimage import distance_transform_edt

from backend.domain.floor import Grid, blocked
from backend.domain.placement import (
    POINTS_MAX_RESIDUAL_M,
    Piece,
    Placement,
    blocked_share,
    misfit,
    piece_from_doc,
    placement_json,
)
from backend.domain.spec import StoreSpec

CELL_M = 0.05
CART_MARGIN_M = 0.2
CLIP_M = 0.5
MAX_BLOCKED = 0.03
MAX_SCAN_M = 0.22
MIN_MARGIN = 0.04  # cost gap to the best pose more than a metre away
# look-alike test where the search spans more than an aisle or two: the poses more than a metre
# away are refined (this many) before the margin is taken, as the best one is. Along one straight
# aisle every pose costs the same, so a chained search near its anchor keeps the coarse margin.
# Chosen by worker/sweeps/placement_margin.py on the egocart tour train-00: 6 fewer unanchored
# placements (46 -> 40), the same 0 misplaced and 21 clicks once clicks chain again
ALTERNATIVES = 4
# chained searches wider than this (gaps over 2.8 s) refine their alternatives too, as the
# whole-floor search does: a coarse margin of 0.041 let a piece chained 6 m wide into the
# neighbouring aisle of the crosswise layout (held out; that is why this was looked at). Chosen by
# worker/sweeps/chain_trust.py on the egocart tours (validation): 4-5 m cost no click there (42,
# 0 misplaced either way, 87 instead of 90 placed before the clicks), 3 m and less 6 clicks more
FAIR_RADIUS_M = 4.0
SCAN_KEEP = 1500  # scan points kept per piece in the placement file (the refinement's sample)

CHAIN_SPEED_MPS = 1.3  # walking pace and a little more
CHAIN_MAX_RADIUS_M = 10.0  # beyond this the whole floor is searched
# second look: a chained pose costing more than this is searched again this much wider. Chosen by
# worker/sweeps/chain_placement.py on the egocart layout's two mapping tours (validation): 2
# misplaced pieces -> 0, 93 -> 95 of 105 placed without clicks; 0.09-0.12 gave the same result
CHAIN_RECHECK_COST = 0.10
CHAIN_WIDE_M = 2.0
# the second look refines its look-alike alternatives when it is wider than this, as a first
# search does. Tried 2026-12-21: refining them always (0) changed nothing on the egocart tours
# (validation, worker/sweeps/chain_trust.py), and the crosswise piece it was meant for
# (train-01.66, 1 s, 2.6 m off) stayed misplaced with 3 clicks more: not kept
WIDE_FAIR_RADIUS_M = FAIR_RADIUS_M
# a chained piece starts facing about where the previous one ended: SfM's first keyframes are
# loose by a few degrees, and the cart turns at most about 90 deg/s during a break
CHAIN_TURN_DEG = 25.0
CHAIN_TURN_DEG_S = 90.0
# a placed piece whose own fit costs more than this is no anchor for the pieces after it (they
# chain from the last piece that fits well, across the longer gap, or search the whole floor)
CHAIN_ANCHOR_MAX_COST = float("inf")
# a chained pose (after the second look) that still costs more than this waits for the admin,
# whatever its margin. Chosen by worker/sweeps/chain_trust.py on all 10 mapping videos of the
# egocart layout (validation, 2026-12-21; docs/onboarding.md): misplaced pieces 6 -> 0 for 135
# -> 159 clicks; 0.16 and 0.14 left 1, 0.10 also 0 with 177 clicks. The misplaced pieces' roots
# there cost 0.13-0.19 where 292 of the 299 right chained ones cost <= 0.12
CHAIN_MAX_COST = 0.12

# two rules for chains re-made after a click, off: swept by worker/sweeps/chain_trust.py on the
# seed-11 random layout's tours (validation, 2026-12-21; docs/onboarding.md). A chain stops once
# the gaps it bridged since the admin's piece add up to more than this many seconds (3-8 s: one
# misplaced piece more and 6-9 more clicks) ...
CHAIN_MAX_GAP_SUM_S = float("inf")
# ... or at a piece the whole-floor search placed (past its look-alike test) when the chained pose
# is more than this many metres (mean over its path) from that pose (1-2 m: no change)
RECHAIN_SEARCH_CONFLICT_M = float("inf")

ADMIN_METHODS = ("points", "moved")
# an admin's piece shorter than this is no anchor for the pieces after it (its heading from two
# clicks is loose): chosen by worker/sweeps/placement_margin.py on the egocart tour train-00
RECHAIN_MIN_PATH_M = 2.0
# a mapping video whose pieces fit the plan (free space, depth on the shelves) for less than this
# share of their keyframes is not taken as this store's (plan_fit). Chosen by
# worker/sweeps/plan_fit.py on the egocart tour train-00 (validation): 1.00 on its own plan, 0.68
# on the crosswise layout's, 0.60 on a random layout's (seed 1); about the middle
MIN_PLAN_FIT = 0.85
# a chained search takes, of the poses costing at most this more than its cheapest, the one
# nearest where its anchor ended (``tie_pose``). Chosen by worker/sweeps/chain_trust.py on the
# seed-15 random layout's 10 mapping videos (held out the session before, validation since,
# 2026-12-22): misplaced pieces 2 -> 1 (a 22 m corridor piece 2.8 m along the corridor), mean
# label error 0.091 -> 0.074 m, the same 201 clicks, for 0.002 and 0.005 alike; 0.01 also 1
# misplaced, 0.4 points fewer frames labelled
CHAIN_TIE_COST = 0.005
TIE_PLACES = 8  # other places ``tie_pose`` looks at, besides the best one
# An admin's points say where a piece is, not to the degree how it is turned: a click lands a
# couple of decimetres from where the keyframe was (``CLICK_SIGMA_M``), and over a short piece that
# turns it by tens of degrees (on make demo's store, 15 pieces of 0.7-2.3 s placed from the
# bench's 3 clicks of 0.2 m noise were more than 30 deg off in heading). So the plan sets the fine
# pose of a piece the points placed (``settle_points``): turns within what the points cannot tell
# (2.5 sigma of the rotation their spread allows, at most ``SETTLE_MAX_TURN_DEG``), shifts within
# ``SETTLE_SHIFT_M``, keeping the points within ``PlacementRules.points_settle_m`` (mean); the
# pose taken minimises the plan's cost plus ``SETTLE_RESIDUAL_WEIGHT`` x the points' residual, so
# where the plan cannot tell (along an aisle) the points decide.
CLICK_SIGMA_M = 0.25
SETTLE_MAX_TURN_DEG = 45.0
SETTLE_SHIFT_M = 0.3
SETTLE_RESIDUAL_WEIGHT = 0.2
POINTS_SETTLE_M = 0.4


@dataclass(frozen=True)
class PlacementRules:
    """The settings of the search and the chaining, in one value: the mapping job, the API's
    re-chaining and the bench use the defaults; a sweep varies them (``worker/sweeps/``)."""

    min_margin: float = MIN_MARGIN
    alternatives: int = ALTERNATIVES
    fair_radius_m: float = FAIR_RADIUS_M
    wide_fair_radius_m: float = WIDE_FAIR_RADIUS_M
    recheck_cost: float = CHAIN_RECHECK_COST
    wide_m: float = CHAIN_WIDE_M
    rechain_min_path_m: float = RECHAIN_MIN_PATH_M
    anchor_max_cost: float = CHAIN_ANCHOR_MAX_COST
    points_max_residual_m: float = POINTS_MAX_RESIDUAL_M
    max_gap_sum_s: float = CHAIN_MAX_GAP_SUM_S
    search_conflict_m: float = RECHAIN_SEARCH_CONFLICT_M
    chain_max_cost: float = CHAIN_MAX_COST
    points_settle_m: float = POINTS_SETTLE_M  # 0: an admin's points place a piece as they fit
    tie_cost: float = CHAIN_TIE_COST  # 0: a chained search takes its cheapest pose (``tie_pose``)

    def anchors(self, cost: float | None) -> bool:
        """Whether the later pieces of a run may be chained from a placed piece of this cost
        (None or NaN: an admin's pose, never scored by the search)."""
        return cost is None or math.isnan(cost) or cost <= self.anchor_max_cost


RULES = PlacementRules()


@dataclass
class PlanGrids:
    grid: Grid
    blocked: np.ndarray  # [iy, ix] obstacle grown by the cart margin (or off the plan)
    dist: np.ndarray  # [iy, ix] metres to the nearest tall obstacle edge
    # the two cost terms as flat float32 tables with a one-cell border of their value off the
    # plan (made on first use): the search's lookups are then one integer gather per point
    _tables: tuple[np.ndarray, np.ndarray] | None = field(default=None, init=False, repr=False)

    @classmethod
    def for_spec(cls, spec: StoreSpec, camera_height_m: float | None = None) -> PlanGrids:
        h = spec.camera_height_m if camera_height_m is None else camera_height_m
        grid = Grid.for_spec(spec, CELL_M)
        gx, gy = grid.centres()
        grown = blocked(spec, gx, gy, CART_MARGIN_M)
        tall = spec.model_copy(
            update={"obstacles": [o for o in spec.obstacles if o.height_m > h + 0.05]}
        )
        occ = blocked(tall, gx, gy, 0.0)
        dist = (distance_transform_edt(~occ) + distance_transform_edt(occ)) * CELL_M
        return cls(grid, grown, dist.astype(np.float32))

    def lookup(self, a: np.ndarray, xs: np.ndarray, ys: np.ndarray, outside: float) -> np.ndarray:
        ny, nx = a.shape
        ix = np.floor(xs / CELL_M).astype(np.int64)
        iy = np.floor(ys / CELL_M).astype(np.int64)
        ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        out = np.full(xs.shape, outside, np.float32)
        out[ok] = a[iy[ok], ix[ok]]
        return out

    def tables(self) -> tuple[np.ndarray, np.ndarray]:
        """(blocked share, scan distance clipped at ``CLIP_M``) per cell, flat, bordered."""
        if self._tables is None:
            blk = np.pad(self.blocked.astype(np.float32), 1, constant_values=1.0)
            dst = np.pad(
                np.minimum(self.dist, CLIP_M).astype(np.float32), 1, constant_values=CLIP_M
            )
            self._tables = (blk.ravel(), dst.ravel())
        return self._tables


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


def _lattice(t: np.ndarray) -> np.ndarray | None:
    """Whole-cell steps of each translation from the first, or None when they are not."""
    if not len(t) or not np.isfinite(t).all():
        return None
    k = np.rint((t - t[0]) / CELL_M)
    return k.astype(np.int32) if np.allclose(k * CELL_M, t - t[0], atol=1e-6) else None


def _gather(
    g: PlanGrids,
    table: np.ndarray,
    Q: np.ndarray,
    t0: tuple[float, float],
    kx: np.ndarray,
    ky: np.ndarray,
) -> np.ndarray:
    """Mean of ``table`` over the points ``Q`` moved by ``t0`` plus (kx, ky) cells, per move."""
    ny, nx = g.blocked.shape

    def cells(v: np.ndarray, n: int, k: np.ndarray) -> np.ndarray:
        # a point this far off stays off the plan at every step: clipped there, so that int32
        # cannot overflow (a degenerate camera can sit kilometres away); NaN counts as off too
        reach = int(np.abs(k).max()) + 2
        c = np.floor(v / CELL_M)
        c = np.where(np.isfinite(c), c, -reach)
        return np.clip(c, -reach, n + reach).astype(np.int32)

    qx = cells(Q[:, 0] + t0[0], nx, kx)
    qy = cells(Q[:, 1] + t0[1], ny, ky)
    ix = qx[None, :] + kx[:, None]
    iy = qy[None, :] + ky[:, None]
    np.clip(ix, -1, nx, out=ix)
    np.clip(iy, -1, ny, out=iy)
    iy += 1
    iy *= nx + 2
    iy += ix
    iy += 1
    return table.take(iy).mean(1)


def _best_costs(
    g: PlanGrids, P: np.ndarray, S: np.ndarray, tx: np.ndarray, ty: np.ndarray, keep: int
) -> np.ndarray:
    """The costs of ``_costs`` where they can be among the ``keep`` lowest, +inf elsewhere.

    Translations on a lattice of whole cells (every search's are) need no float arithmetic per
    point: a point's cell is its cell at the first translation plus the lattice step. The path
    term is taken for every pose first; the scan term (5 times the points) only for the poses
    whose path term alone does not already rule them out (``cost >= 2 x blocked``)."""
    kx, ky = _lattice(tx), _lattice(ty)
    if _REFERENCE or kx is None or ky is None:
        return _costs(g, P, S, tx, ty)[0]
    blk_t, dst_t = g.tables()
    t0 = (float(tx[0]), float(ty[0]))
    lower = 2.0 * _gather(g, blk_t, P, t0, kx, ky)
    if not len(S):
        return lower
    cost = np.full(len(tx), np.inf)
    order = np.argsort(lower, kind="stable")
    first = order[: max(keep, 32)]
    cost[first] = lower[first] + _gather(g, dst_t, S, t0, kx[first], ky[first])
    bound = np.partition(cost[first], keep - 1)[keep - 1] if len(first) >= keep else np.inf
    rest = order[len(first) :]
    rest = rest[lower[rest] <= bound]
    if len(rest):
        cost[rest] = lower[rest] + _gather(g, dst_t, S, t0, kx[rest], ky[rest])
    return cost


_REFERENCE = False


@contextmanager
def reference_costs() -> Iterator[None]:
    """Inside the block every search scores every pose with the plain per-point lookups
    (``PlanGrids.lookup``): the baseline `egocart bench placement` times the fast path against."""
    global _REFERENCE
    before, _REFERENCE = _REFERENCE, True
    try:
        yield
    finally:
        _REFERENCE = before


def _sub(a: np.ndarray, n: int) -> np.ndarray:
    return a if len(a) <= n else a[np.linspace(0, len(a) - 1, n).astype(np.int64)]


def score_pose(
    g: PlanGrids, xy: np.ndarray, scan: np.ndarray, R: np.ndarray, t: np.ndarray
) -> tuple[float, float, float]:
    """(cost, blocked share, scan distance in m) of the piece placed by ``x -> R x + t``, on the
    same samples the search refines on. ``R`` may hold a scale or a mirror (an admin's fit)."""
    R, t = np.asarray(R, np.float64), np.asarray(t, np.float64)
    P = _sub(np.asarray(xy, np.float64), 200) @ R.T
    S = _sub(np.asarray(scan, np.float64).reshape(-1, 2), SCAN_KEEP) @ R.T
    c, b, s = _costs(g, P, S, np.array([t[0]]), np.array([t[1]]))
    return float(c[0]), float(b[0]), float(s[0])


def search(
    g: PlanGrids,
    xy: np.ndarray,
    scan: np.ndarray,
    anchor: tuple[float, float] | None,
    radius: float,
    method: str,
    heading: tuple[float, float] | None = None,
    uv0: np.ndarray | None = None,
    alternatives: int = ALTERNATIVES,
    tie_cost: float = 0.0,
) -> Placement:
    """Best rigid pose of a piece: its first keyframe within ``radius`` of ``anchor`` (or anywhere).

    ``heading`` = (angle, tolerance) in radians, with ``uv0`` the piece's first heading in its own
    frame: only turns that put that heading within the tolerance of the angle are tried (a cart
    cannot turn far in the seconds between two pieces of one run).

    ``tie_cost`` > 0 with an ``anchor``: of the refined poses of distinct places (a metre apart)
    that cost at most this more than the best, the one whose first keyframe is nearest the anchor
    is taken (``tie_pose``); the look-alike margin is the best pose's, as without it."""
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
        cost = _best_costs(g, P, S, tx, ty, 3)
        order = np.argsort(cost, kind="stable")[:3]
        for i in order:
            best_per_theta.append((float(cost[i]), float(th), float(tx[i]), float(ty[i])))
    best_per_theta.sort()
    # refine the best few coarse poses
    refined = sorted(_refine(g, xy, scan, *c) for c in best_per_theta[:4])
    c_ref, th1, tx1, ty1 = refined[0]
    R1, t1 = _rot(th1), np.array([tx1, ty1])
    W1 = xy @ R1.T + t1
    c1, b1, s1 = score_pose(g, xy, scan, R1, t1)
    # the best pose whose path is more than a metre away from the best one: the look-alike aisle.
    # Refined like the best one (``alternatives`` of them, each a metre from the others), since
    # a coarse cost against a refined one overstates the margin: on the demo store a piece in a
    # look-alike aisle 5.4 m off passed with a margin of 0.057 over the true pose, whose refined
    # cost was the same as its own. (With alternatives <= 0: the best other place's coarse cost.)
    # The tie rule (``tie_pose``) looks at up to ``TIE_PLACES`` other places, refined once for both.
    n_tie = TIE_PLACES if tie_cost > 0 and anchor is not None else 0
    n_refine = max(alternatives, n_tie)
    places = list(itertools.islice(_places(xy, best_per_theta, W1), max(n_refine, 1)))
    others = [_refine(g, xy, scan, *c) for c in places[:n_refine]]
    best_alt = float("inf")
    if alternatives <= 0 and places:
        best_alt = places[0][0]
    elif alternatives > 0:
        best_alt = min((c[0] for c in others[:alternatives]), default=best_alt)
    margin = best_alt - c_ref if math.isfinite(best_alt) else float("inf")
    if n_tie:
        assert anchor is not None
        th1, tx1, ty1 = tie_pose(xy, [refined[0], *others[:n_tie]], anchor, tie_cost)
        R1, t1 = _rot(th1), np.array([tx1, ty1])
        c1, b1, s1 = score_pose(g, xy, scan, R1, t1)
    return Placement(R1, t1, method, c1, b1, s1, margin)


def _places(
    xy: np.ndarray, coarse: list[tuple[float, float, float, float]], W0: np.ndarray
) -> Iterator[tuple[float, float, float, float]]:
    """The coarse poses (in their order) whose path lies more than a metre (mean) from ``W0``
    and from every pose yielded before: one per other place."""
    seen = [W0]
    for c, th, tx, ty in coarse:
        W = xy @ _rot(th).T + np.array([tx, ty])
        if any(np.mean(np.linalg.norm(W - A, axis=1)) <= 1.0 for A in seen):
            continue
        seen.append(W)
        yield c, th, tx, ty


def tie_pose(
    xy: np.ndarray,
    cands: list[tuple[float, float, float, float]],
    anchor: tuple[float, float],
    tie_cost: float,
) -> tuple[float, float, float]:
    """Where the plan cannot tell poses apart, the cart's motion does: of the refined poses
    ``cands`` (cost, angle, tx, ty; the best one and the best of each other place, ``_places``)
    those costing at most ``tie_cost`` more than the cheapest, the one whose first keyframe is
    nearest ``anchor``; (angle, tx, ty).

    Why: along a straight corridor every shift costs about the same, and a coarse pose that
    happens to sit on the 3 deg / 0.2 m lattice beats the true one before refinement. On the
    seed-15 layout a 22 m corridor piece chained across a 1.9 s gap was placed 2.8 m along the
    corridor from where its anchor ended, at a refined cost of 0.0604 against 0.0602 at the truth."""
    c_min = min(c[0] for c in cands)
    a = np.asarray(anchor, np.float64)
    near = [c for c in cands if c[0] <= c_min + tie_cost]
    pick = min(near, key=lambda c: float(np.linalg.norm(_rot(c[1]) @ xy[0] + c[2:] - a)))
    return pick[1], pick[2], pick[3]


def _refine(
    g: PlanGrids, xy: np.ndarray, scan: np.ndarray, c0: float, th0: float, tx0: float, ty0: float
) -> tuple[float, float, float, float]:
    """A coarse pose refined: turns of +-3 deg in 0.5 deg about its first keyframe, then shifts of
    up to 0.25 m in 5 cm, on the finer samples; (cost, angle, tx, ty)."""
    fine_th = th0 + np.radians(np.arange(-3.0, 3.01, 0.5))
    rr = np.arange(-0.25, 0.251, 0.05)
    dx, dy = np.meshgrid(rr, rr)
    best = (c0, th0, tx0, ty0)
    P0, S0 = _sub(xy, 200), _sub(scan, SCAN_KEEP)
    first = _rot(th0) @ xy[0] + np.array([tx0, ty0])
    for th in fine_th:
        R = _rot(th)
        P, S = P0 @ R.T, S0 @ R.T
        # keep the same first-keyframe position while turning, then shift
        tx = first[0] - P[0, 0] + dx.ravel()
        ty = first[1] - P[0, 1] + dy.ravel()
        cost = _best_costs(g, P, S, tx, ty, 1)
        i = int(np.argmin(cost))
        if cost[i] < best[0]:
            best = (float(cost[i]), float(th), float(tx[i]), float(ty[i]))
    return best


def accepted(p: Placement, min_margin: float = MIN_MARGIN) -> bool:
    return p.blocked_frac <= MAX_BLOCKED and p.scan_m <= MAX_SCAN_M and p.margin >= min_margin


def chain_search(
    g: PlanGrids,
    prev: tuple[Piece, Placement],
    p: Piece,
    scan: np.ndarray,
    fps: float,
    rules: PlacementRules = RULES,
) -> Placement | None:
    """Best pose of ``p`` near where the placed piece ``prev`` of the same run was when ``p``
    starts (as far as a cart rolls in the gap, facing about the same way); None when the gap is
    too long for that to limit anything (search the whole floor instead)."""
    pp, ppl = prev
    k, gap_s = _tie(pp, p, fps, back=False)
    ends, facings = ppl.apply(pp.xy[k : k + 1], pp.uv[k : k + 1])
    return _anchored(g, p.xy, p.uv[0], scan, ends[0], facings[0], gap_s, "chain", rules)


def chain_search_back(
    g: PlanGrids,
    nxt: tuple[Piece, Placement],
    p: Piece,
    scan: np.ndarray,
    fps: float,
    rules: PlacementRules = RULES,
) -> Placement | None:
    """``chain_search`` backwards in time: the best pose of ``p`` whose *last* keyframe is near
    where the placed later piece ``nxt`` of the same run was when ``p`` ends, facing about the
    same way (method ``chain-back``). The admin may place any piece first; the waiting pieces
    before it hang on it as the later ones do."""
    nq, npl = nxt
    k, gap_s = _tie(nq, p, fps, back=True)
    starts, facings = npl.apply(nq.xy[k : k + 1], nq.uv[k : k + 1])
    # the search ties a piece's first keyframe to the anchor: hand it the path last to first
    # (a rigid pose does not depend on the order of the points it moves)
    xy = np.ascontiguousarray(p.xy[::-1])
    return _anchored(g, xy, p.uv[-1], scan, starts[0], facings[0], gap_s, "chain-back", rules)


def _anchored(
    g: PlanGrids,
    xy: np.ndarray,
    uv0: np.ndarray,
    scan: np.ndarray,
    at: np.ndarray,
    heading: np.ndarray,
    gap_s: float,
    method: str,
    rules: PlacementRules,
) -> Placement | None:
    """Best pose of a path whose first point is as far from ``at`` as a cart rolls in ``gap_s``,
    its first heading ``uv0`` about ``heading``; None when that is too far to limit anything."""
    # as far as a cart can roll in the gap: a tighter cap put the piece where it could not be,
    # and a look-alike spot inside the cap passed the checks
    r = 0.4 + CHAIN_SPEED_MPS * gap_s
    if r > CHAIN_MAX_RADIUS_M:
        return None
    tol = min(np.pi, math.radians(CHAIN_TURN_DEG + CHAIN_TURN_DEG_S * gap_s))
    anchor = (float(at[0]), float(at[1]))
    facing = (math.atan2(heading[1], heading[0]), tol)
    alts = rules.alternatives if r > rules.fair_radius_m else 0
    pl = search(g, xy, scan, anchor, r, method, facing, uv0, alts, rules.tie_cost)
    wide_m = rules.wide_m
    if pl.cost > rules.recheck_cost and wide_m > 0:
        # a poor fit near the anchor: the anchor piece's end may have drifted (scale creeps
        # down a long aisle). Look wider; take a clearly better pose there, and leave the piece
        # to the admin when it is not clear.
        alts = rules.alternatives if r + wide_m > rules.wide_fair_radius_m else 0
        wide = search(g, xy, scan, anchor, r + wide_m, method, facing, uv0, alts, rules.tie_cost)
        if wide.cost < pl.cost - 1e-6:  # a better pose further off
            if not accepted(wide, rules.min_margin):  # ... but not a clear one
                wide.margin = min(wide.margin, 0.0)
            pl = wide
    if pl.cost > rules.chain_max_cost:
        # still a poor fit: the path or its anchor is likely wrong, and a look-alike spot that
        # fits poorly too can pass the margin test
        pl.margin = min(pl.margin, 0.0)
    return pl


def scan_json(scan: np.ndarray) -> list[list[float]]:
    """A piece's scan as kept in the placement file: the refinement's sample, to the centimetre."""
    return np.round(_sub(np.asarray(scan, np.float64).reshape(-1, 2), SCAN_KEEP), 2).tolist()


def scan_of(d: dict[str, Any]) -> np.ndarray | None:
    """The scan a placement file keeps for a piece (None: a file written before scans were kept,
    or a piece without depth)."""
    s = d.get("scan")
    if not s:
        return None
    return np.asarray(s, np.float64).reshape(-1, 2)


def _placement_of(d: dict[str, Any]) -> Placement | None:
    pl = d.get("placement")
    if pl is None:
        return None
    nan = float("nan")
    return Placement(
        np.asarray(pl["R"], np.float64), np.asarray(pl["t"], np.float64), pl["method"],
        nan, nan, nan, nan,
    )  # fmt: skip


def rescore(d: dict[str, Any], g: PlanGrids) -> None:
    """Fill in the plan's cost and depth-against-shelves distance of a piece's current placement
    (an admin's points or drag), when the placement file keeps the piece's scan."""
    pl, scan = d.get("placement"), scan_of(d)
    if pl is None or scan is None:
        return
    cost, _b, scan_m = score_pose(g, np.asarray(d["xy"], np.float64), scan, pl["R"], pl["t"])
    pl["cost"], pl["scan_m"] = round(cost, 4), round(scan_m, 4)


def settle_points(
    d: dict[str, Any],
    g: PlanGrids,
    rules: PlacementRules = RULES,
    *,
    spec: StoreSpec | None = None,
) -> None:
    """Score an admin's placement of a piece on the plan (``rescore``); a placement by points is
    first settled on the plan: the pose near the points' fit that fits the plan best while the
    points stay within ``rules.points_settle_m`` of their keyframes (see ``CLICK_SIGMA_M``). The
    settled placement records its turn and shift from the points' fit (``settled``); one the plan
    could not better (no such pose keeps to free space with its depth on the shelves) keeps the
    points' fit, with ``settled`` null. With ``spec``, a settled placement's share of keyframes
    inside the plan's obstacles is taken again (``blocked_share``, as ``set_points`` took it)."""
    pl, scan = d.get("placement"), scan_of(d)
    if (
        pl is not None
        and scan is not None
        and pl.get("method") == "points"
        and "settled" not in pl
        and rules.points_settle_m > 0
    ):
        piece = piece_from_doc(d)
        pl["settled"] = _settle(piece, pl, scan, g, rules.points_settle_m)
        if pl["settled"] is not None and spec is not None:
            placed = piece.xy @ np.asarray(pl["R"]).T + np.asarray(pl["t"])
            pl["blocked_frac"] = round(blocked_share(spec, placed), 4)
    rescore(d, g)


def _settle(
    piece: Piece, pl: dict[str, Any], scan: np.ndarray, g: PlanGrids, max_residual_m: float
) -> dict[str, float] | None:
    idx = {int(f): i for i, f in enumerate(piece.frames)}
    pts = [(idx[int(f)], float(x), float(y)) for f, x, y in pl.get("points", []) if int(f) in idx]
    if len(pts) < 2:
        return None
    A0, t0 = np.asarray(pl["R"], np.float64), np.asarray(pl["t"], np.float64)
    P = piece.xy[[i for i, _x, _y in pts]]
    Q = np.array([[x, y] for _i, x, y in pts])
    c = Q.mean(0)
    spread = float(np.sqrt(((Q - c) ** 2).sum()))
    half = min(SETTLE_MAX_TURN_DEG, math.degrees(2.5 * CLICK_SIGMA_M / max(spread, 1e-6)))
    n_turn = max(1, math.ceil(half))  # about a degree apart, and 0 among them
    turns = np.radians(np.linspace(-half, half, 2 * n_turn + 1))
    rr = np.arange(-SETTLE_SHIFT_M, SETTLE_SHIFT_M + 1e-9, CELL_M)
    dx, dy = (a.ravel() for a in np.meshgrid(rr, rr))
    Pc, Sc = _sub(piece.xy, 200), _sub(scan, SCAN_KEEP)
    best: tuple[float, float, int] | None = None  # (objective, turn, shift index)
    start = None
    for j, th in enumerate(turns):
        A = _rot(float(th)) @ A0
        t = _rot(float(th)) @ (t0 - c) + c  # turned about the points' centre
        cost = _best_costs(g, Pc @ A.T, Sc @ A.T, t[0] + dx, t[1] + dy, len(dx))
        off = P @ A.T + t - Q  # (points, 2) before the shift
        res = np.linalg.norm(off[None, :, :] + np.stack([dx, dy], 1)[:, None, :], axis=2).mean(1)
        obj = np.where(res <= max_residual_m, cost + SETTLE_RESIDUAL_WEIGHT * res, np.inf)
        k = int(np.argmin(obj))
        if best is None or obj[k] < best[0]:
            best = (float(obj[k]), float(th), k)
        if j == n_turn:  # no turn: the points' own fit is the pose without a shift
            k0 = int(np.argmin(dx**2 + dy**2))
            start = float(obj[k0])
    assert best is not None
    _obj, th, k = best
    A = _rot(th) @ A0
    t = _rot(th) @ (t0 - c) + c + np.array([dx[k], dy[k]])
    if start is not None and best[0] >= start - 1e-9:
        return None  # the points' own fit is the best the plan can tell
    _cost, blk, scan_m = score_pose(g, piece.xy, scan, A, t)
    if blk > MAX_BLOCKED or scan_m > MAX_SCAN_M:
        return None  # the plan cannot tell here either: keep the points' fit
    pl["R"] = [[float(v) for v in row] for row in A]
    pl["t"] = [float(v) for v in t]
    pl["residual_m"] = round(float(np.mean(np.linalg.norm(P @ A.T + t - Q, axis=1))), 4)
    return {"turn_deg": round(math.degrees(th), 2), "shift_m": round(math.hypot(dx[k], dy[k]), 3)}


def rechain_after(
    doc: dict[str, Any],
    piece_id: str,
    g: PlanGrids,
    rules: PlacementRules = RULES,
) -> list[str]:
    """After the admin placed ``piece_id``, search again, chained from it, the other pieces of its
    run whose place hung on it; returns the ids of the pieces placed anew.

    Walking forward from the admin's piece: a piece waiting for points, one placed by a
    whole-floor search (no anchor), or one chained from a piece that moved in this pass is searched
    again, chained from the last piece placed in this pass (the admin's first). A pose that passes
    the acceptance test replaces what it had; one that does not leaves a waiting or whole-floor
    piece as it was and takes back a chained one (its anchor moved, so its place is no longer
    known). The walk stops at a piece chained from an anchor the admin did not change (the rest of
    the run stands on it), at the next piece the admin placed, or where the gap is longer than a
    cart rolls within the chaining radius. Then the same walk backwards in time, from the admin's
    piece over the pieces before it (``chain_search_back``): the admin may place a long piece
    first, and the short ones before it follow. Pieces without a kept scan are skipped, and
    nothing is chained from an admin's piece whose path is shorter than
    ``rules.rechain_min_path_m``: two clicks 0.2 m off on a 1.3 m piece turn it enough to put the
    next piece 2 m off."""
    by_id = {d["id"]: d for d in doc["pieces"]}
    start = by_id.get(piece_id)
    if start is None or start.get("placement") is None:
        return []
    run_id = start["run_id"]
    fps = next((float(r["fps"]) for r in doc.get("runs", []) if r["run_id"] == run_id), None)
    if not fps:
        return []
    run = sorted(
        (d for d in doc["pieces"] if d["run_id"] == run_id), key=lambda d: int(d["frames"][0])
    )
    first = int(start["frames"][0])
    admin = (piece_from_doc(start), _placement_of(start))
    assert admin[1] is not None
    placed_path = admin[1].apply(admin[0].xy, admin[0].uv)[0]
    if float(np.linalg.norm(np.diff(placed_path, axis=0), axis=1).sum()) < rules.rechain_min_path_m:
        return []
    moved: set[str] = {piece_id}
    changed: list[str] = []
    later = [d for d in run if int(d["frames"][0]) > first and d["id"] != piece_id]
    earlier = [d for d in run if int(d["frames"][0]) < first and d["id"] != piece_id]
    _walk(later, (admin[0], admin[1]), piece_id, g, fps, rules, moved, changed, back=False)
    _walk(earlier[::-1], (admin[0], admin[1]), piece_id, g, fps, rules, moved, changed, back=True)
    return changed


def _walk(
    pieces: list[dict[str, Any]],
    anchor: tuple[Piece, Placement],
    anchor_id: str,
    g: PlanGrids,
    fps: float,
    rules: PlacementRules,
    moved: set[str],
    changed: list[str],
    back: bool,
) -> None:
    """One direction of ``rechain_after``: ``pieces`` in walking order, away from the anchor."""
    last_placed = anchor_id
    chained = "chain-back" if back else "chain"
    gap_sum = 0.0  # seconds of gap bridged since the admin's piece, along the anchors
    for d in pieces:
        pl_now = d.get("placement")
        method = None if pl_now is None else pl_now.get("method")
        if method in ADMIN_METHODS:
            break  # the admin placed this one: the pieces beyond it hang on it
        # files from before anchors were kept: a chain hangs on the last placed piece before it
        source = (pl_now or {}).get("chained_from", last_placed) if method == chained else None
        if method not in (None, "search") and source not in moved:
            break  # its anchor stands: so does the rest of the run
        scan = scan_of(d)
        piece = piece_from_doc(d)
        if scan is None or not math.isfinite(piece.scale) or misfit(d):
            continue  # nothing to search with, or the admin's points showed its path is wrong
        gap = _tie(anchor[0], piece, fps, back)[1]
        if gap_sum + gap > rules.max_gap_sum_s:
            break  # the chain has bridged too much since the admin's piece
        find = chain_search_back if back else chain_search
        pl = find(g, anchor, piece, scan, fps, rules)
        if pl is None:
            break  # too long a gap: nothing ties the rest of the run to the admin's piece
        if accepted(pl, rules.min_margin):
            if pl_now and method == "search" and _apart_m(piece, pl, d) > rules.search_conflict_m:
                break  # the whole-floor search placed it elsewhere: the chain has drifted
            out = placement_json(pl)
            assert out is not None
            out["chained_from"] = anchor_id
            d["placement"], d["candidate"], d["status"] = out, dict(out), "placed"
            changed.append(d["id"])
            moved.add(d["id"])
            if rules.anchors(pl.cost):
                anchor, anchor_id = (piece, pl), d["id"]
                gap_sum += gap
        elif method == chained:  # chained from a piece that moved: no longer known
            d["placement"], d["candidate"], d["status"] = None, placement_json(pl), "needs points"
            moved.add(d["id"])
        elif pl_now is None:
            d["candidate"] = placement_json(pl)
        if d.get("placement") is not None:
            last_placed = d["id"]


def _apart_m(p: Piece, pl: Placement, d: dict[str, Any]) -> float:
    """Mean distance (m) between a piece's keyframes placed by ``pl`` and by its stored placement."""
    stored = _placement_of(d)
    assert stored is not None
    return float(
        np.linalg.norm(pl.apply(p.xy, p.uv)[0] - stored.apply(p.xy, p.uv)[0], axis=1).mean()
    )


def _tie(anchor: Piece, p: Piece, fps: float, back: bool) -> tuple[int, float]:
    """The anchor's keyframe a chained search ties ``p`` to, and the seconds between them (0
    where they overlap). Forward: the anchor's last keyframe, or, where the two overlap (sub-models
    of one segment can share keyframes), its keyframe at ``p``'s start. Backward: its first
    keyframe, or its keyframe at ``p``'s end."""
    if back:
        k = max(int(np.searchsorted(anchor.frames, p.frames[-1], side="right")) - 1, 0)
        return k, max(0.0, (int(anchor.frames[k]) - int(p.frames[-1])) / fps)
    k = min(int(np.searchsorted(anchor.frames, p.frames[0])), len(anchor.frames) - 1)
    return k, max(0.0, (int(p.frames[0]) - int(anchor.frames[k])) / fps)


def mark_chains(docs: list[dict[str, Any]], rules: PlacementRules = RULES) -> None:
    """Record on each chained placement of a run's pieces (in time order, as ``place_run`` placed
    them) the piece it was chained from: the last placed piece before it that is an anchor
    (``rules.anchors``)."""
    last: str | None = None
    for d in docs:
        pl = d.get("placement")
        if pl is None:
            continue
        if pl.get("method") == "chain" and last is not None:
            pl["chained_from"] = last
        if rules.anchors(pl.get("cost")):
            last = d["id"]


def plan_fit(doc: dict[str, Any]) -> dict[str, Any]:
    """How much of a mapped video fits this store's plan at all: the share of the keyframes of its
    pieces with depth whose best pose found keeps to free space and has its depth end on the
    shelves (``MAX_BLOCKED``, ``MAX_SCAN_M``), unique or not. A video of this store fits almost
    everywhere even where a look-alike aisle keeps a piece waiting; a video of another store has
    no such pose for most of its path."""
    fit = total = placed = 0
    for d in doc["pieces"]:
        pl = d.get("placement") or d.get("candidate")
        if d.get("scale") is None or pl is None:
            continue
        n = len(d["frames"])
        total += n
        placed += n * (d.get("placement") is not None)
        blocked_frac, scan_m = pl.get("blocked_frac"), pl.get("scan_m")
        if blocked_frac is not None and scan_m is not None:
            fit += n * (blocked_frac <= MAX_BLOCKED and scan_m <= MAX_SCAN_M)
    return {
        "keyframes": total,
        "share": round(fit / total, 3) if total else None,
        "placed_share": round(placed / total, 3) if total else None,
    }


def judge_plan_fit(run: dict[str, Any], pieces: list[dict[str, Any]]) -> None:
    """Record on ``run`` how much of it fits the plan (``plan_fit``), and when too little does
    (``MIN_PLAN_FIT``: a video of another store, or of this store before a refit), take back what
    the search placed: those pieces wait for the admin, so nothing of the video trains the store's
    model unless the admin places it."""
    fit = plan_fit({"pieces": pieces})
    run["plan_fit"] = fit["share"]
    run["fits_plan"] = fit["share"] is None or fit["share"] >= MIN_PLAN_FIT
    if run["fits_plan"]:
        return
    for d in pieces:
        pl = d.get("placement")
        if pl is not None and pl.get("method") not in ADMIN_METHODS:
            d["placement"], d["status"] = None, "needs points"
