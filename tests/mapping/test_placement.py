"""Placement and checks on exact geometry (no SfM): a piece in its own frame is put back where it
was by the plan's free space and shelves; a look-alike aisle without an anchor is not guessed;
a scale jump or a flipped heading inside a sub-model cuts it."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest

from backend.domain.planfit import PlacementRules
from tests.mapping.scenes import broken_aisle_run, drive, run_pieces
from worker.mapping.camera import Intrinsics
from worker.mapping.checks import Piece, check_and_cut, scale_cuts
from worker.mapping.placement import PlanGrids, accepted, place_by_points, scan_points, search
from worker.mapping.reconstruct import SubModel
from worker.sim.paths import Planner
from worker.sim.render import Renderer
from worker.sim.store import build_demo_store

CAM = Intrinsics()


@pytest.fixture(scope="module")
def world():  # type: ignore[no-untyped-def]
    spec = build_demo_store()
    return spec, Planner(spec), PlanGrids.for_spec(spec), Renderer(spec, 320, 240)


def _piece(smp: dict, rend: Renderer, th: float, shift: tuple[float, float]):  # type: ignore[no-untyped-def]
    """The ground-truth stretch seen from an arbitrary frame (what SfM + depth scale give)."""
    xy = np.c_[smp["x"], smp["y"]]
    uv = np.c_[smp["u"], smp["v"]]
    c, s = np.cos(th), np.sin(th)
    R = np.array([[c, -s], [s, c]])
    lxy = (xy - xy[0]) @ R.T + np.asarray(shift)
    luv = uv @ R.T
    depths = [rend.render(x, y, u, v)[1] for (x, y), (u, v) in zip(xy, uv, strict=True)]
    return xy, lxy, luv, depths


def test_a_piece_from_the_entrance_is_put_back_where_it_was(world) -> None:  # type: ignore[no-untyped-def]
    spec, planner, grids, rend = world
    smp = drive(planner, spec.entrance, np.pi / 2, [[(1.45, 9.0)]])
    truth, lxy, luv, depths = _piece(smp, rend, th=2.1, shift=(5.0, -3.0))
    scan = scan_points(lxy, luv, depths, CAM)
    pl = search(grids, lxy, scan, spec.entrance, 0.6, "entrance")
    placed, _ = pl.apply(lxy, luv)
    err = np.linalg.norm(placed - truth, axis=1)
    assert accepted(pl), pl
    assert err.mean() < 0.12, err.mean()


def test_a_chained_piece_in_an_aisle_is_put_back_where_it_was(world) -> None:  # type: ignore[no-untyped-def]
    _spec, planner, grids, rend = world
    from worker.sim.store import aisle_centre_x

    x = aisle_centre_x(2)
    smp = drive(planner, (x, 5.2), np.pi / 2, [[(x, 12.0)]])
    truth, lxy, luv, depths = _piece(smp, rend, th=-0.7, shift=(0.0, 0.0))
    scan = scan_points(lxy, luv, depths, CAM)
    # the previous piece ended about a metre from where this one starts
    pl = search(grids, lxy, scan, (x + 0.6, 5.9), 1.5, "chain")
    placed, _ = pl.apply(lxy, luv)
    assert accepted(pl), pl
    assert np.linalg.norm(placed - truth, axis=1).mean() < 0.15


def test_without_an_anchor_a_look_alike_aisle_is_not_a_guess(world) -> None:  # type: ignore[no-untyped-def]
    _spec, planner, grids, rend = world
    from worker.sim.store import aisle_centre_x

    x = aisle_centre_x(3)
    smp = drive(planner, (x, 6.0), np.pi / 2, [[(x, 11.0)]])
    truth, lxy, luv, depths = _piece(smp, rend, th=0.4, shift=(1.0, 1.0))
    pl = search(grids, lxy, scan_points(lxy, luv, depths, CAM), None, 0.0, "search")
    placed, _ = pl.apply(lxy, luv)
    wrong = np.linalg.norm(placed - truth, axis=1).mean() > 0.5
    # a straight aisle looks like its neighbours: either it is placed right or it waits for points
    assert not (accepted(pl) and wrong), pl


def test_admin_points_with_error_place_a_piece_within_their_error(world) -> None:  # type: ignore[no-untyped-def]
    spec, planner, grids, rend = world
    smp = drive(planner, spec.entrance, np.pi / 2, [[(1.45, 9.0)]])
    truth, lxy, luv, _ = _piece(smp, rend, th=1.0, shift=(2.0, 2.0))
    frames = np.arange(len(lxy)) * 4
    piece = Piece("run", frames, lxy, luv, 1.0)
    rng = np.random.default_rng(0)
    idx = [0, len(lxy) // 2, len(lxy) - 1]
    pairs = [(int(frames[i]), *(truth[i] + rng.normal(0, 0.2, 2))) for i in idx]
    pl = place_by_points(piece, pairs, grids)  # type: ignore[arg-type]
    placed, _ = pl.apply(lxy, luv)
    assert np.linalg.norm(placed - truth, axis=1).mean() < 0.3
    with pytest.raises(ValueError, match="at least two points"):
        place_by_points(piece, pairs[:1], grids)  # type: ignore[arg-type]


def _sub(n: int, ratio: np.ndarray, yaw: np.ndarray) -> SubModel:
    """A level camera driving along x in SfM units, heading ``yaw``."""
    C = np.c_[np.arange(n) * 0.1, np.zeros(n), np.zeros(n)]  # world: x forward, z up... in SfM
    Rs = []
    for a in yaw:
        f = np.array([np.cos(a), np.sin(a), 0.0])  # optical axis (camera z)
        down = np.array([0.0, 0.0, -1.0])  # camera y (image down)
        right = np.cross(down, f)  # camera x = y cross z
        Rs.append(np.stack([right, down, f]))  # rows: camera axes in world = cam_from_world
    return SubModel(np.arange(n) * 3, C, np.array(Rs), ratio, np.full(n, 50), 0.5)


def test_checks_cut_a_sub_model_at_a_scale_jump_and_a_heading_flip() -> None:
    n = 60
    ratio = np.r_[np.full(30, 2.0), np.full(30, 2.6)]  # a 30 % scale jump
    assert 28 <= scale_cuts(ratio, 0.05)[0] <= 31
    assert scale_cuts(np.full(n, 2.0) * (1 + 0.01 * np.sin(np.arange(n))), 0.05) == []
    yaw = np.zeros(n)
    yaw[45:] = np.pi  # opposite-facing frames matched on repeated shelf modules
    pieces, dropped = check_and_cut("run", _sub(n, ratio, yaw), fps=10.0)
    spans = [(int(p.frames[0]), int(p.frames[-1])) for p in pieces]
    assert len(pieces) == 3, (spans, dropped)
    assert all(abs(p.scale - (2.0 if p.frames[0] < 90 else 2.6)) < 0.05 for p in pieces)
    assert spans[1][1] < 45 * 3 <= spans[2][0]


def test_a_piece_after_a_long_break_is_placed_right_or_left_for_the_admin(world) -> None:  # type: ignore[no-untyped-def]
    """A run from the entrance, SfM broken twice: for 1.6 s (the next piece is chained on where the
    cart was, facing about the same way) and for 8.4 s (the cart rolled on round a corner). A piece
    that is placed must be placed right: on the 160x120 store a chained search capped at 3 m from
    the last piece put a piece 8.5 m off; the search now reaches as far as a cart can roll."""
    from worker.mapping.pipeline import place_run

    spec, planner, grids, rend = world
    smp = drive(planner, spec.entrance, np.pi / 2, [[(1.45, 10.0)], [(4.05, 10.0), (4.05, 4.0)]])
    n = len(smp["x"])
    cuts = [(0, 14), (17, 27), (47, n)]  # 1.6 s and 8.4 s without a reconstruction
    pieces, truths, depth_of = run_pieces(smp, rend, cuts, [0.3, -1.2, 2.5])
    res = place_run(spec, grids, pieces, depth_of, 10.0, CAM)
    errs = []
    for p, (pl, ok), truth in zip(pieces, res, truths, strict=True):
        assert pl is not None
        placed, _ = pl.apply(p.xy, p.uv)
        errs.append((ok, float(np.linalg.norm(placed - truth, axis=1).mean()), pl.method))
    assert errs[0][0] and errs[0][1] < 0.15, errs  # from the entrance
    assert errs[1][0] and errs[1][1] < 0.15 and errs[1][2] == "chain", errs
    for ok, err, _m in errs:
        assert not (ok and err > 0.5), errs  # placed means placed right


def test_a_chained_piece_looks_wider_when_the_last_piece_drifted(world) -> None:  # type: ignore[no-untyped-def]
    """SfM's scale creeps down a long aisle: the previous piece's last 3 m came out twice as long,
    so its end (the chain's anchor) is about 3 m past where the cart was. The next piece fits the
    plan poorly near that anchor; the second look finds where it really is."""
    from worker.mapping.pipeline import place_run
    from worker.sim.store import aisle_centre_x

    spec, planner, grids, rend = world
    x = aisle_centre_x(2)
    smp = drive(
        planner, spec.entrance, np.pi / 2, [[(1.45, 4.5), (x, 4.5), (x, 12.9)], [(x, 16.0)]]
    )
    inside = np.nonzero((np.abs(smp["x"] - x) < 0.1) & (smp["y"] > 5.5))[0]
    cut = int(inside[np.argmax(smp["y"][inside] > 9.0)])
    pieces, truths, depth_of = run_pieces(
        smp, rend, [(0, cut), (cut + 1, len(smp["x"]))], [0.3, -1.0]
    )
    a = pieces[0]
    run = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(truths[0], axis=0), axis=1))]
    k0 = int(np.argmax(run > run[-1] - 3.0))
    a.xy[k0 + 1 :] = a.xy[k0] + (a.xy[k0 + 1 :] - a.xy[k0]) * 2.0

    def err(recheck: float, wide: float) -> tuple[bool, float]:
        rules = PlacementRules(recheck_cost=recheck, wide_m=wide)
        pl, ok = place_run(spec, grids, pieces, depth_of, 10.0, CAM, rules=rules)[1]
        assert pl is not None
        placed, _ = pl.apply(pieces[1].xy, pieces[1].uv)
        return ok, float(np.median(np.linalg.norm(placed - truths[1], axis=1)))

    ok, e = err(0.10, 2.0)  # the defaults
    assert ok and e < 0.15, e
    _ok, e_before = err(float("inf"), 0.0)  # no second look: pulled towards the drifted anchor
    assert e_before > 0.4, e_before


def _placed_error(
    doc: dict[str, Any], pieces: list[Piece], truths: list[np.ndarray], i: int
) -> float:
    """Mean distance of piece ``i``'s placed path from where the cart really was."""
    pl = doc["pieces"][i]["placement"]
    placed = pieces[i].xy @ np.asarray(pl["R"]).T + np.asarray(pl["t"])
    return float(np.linalg.norm(placed - truths[i], axis=1).mean())


def test_the_admins_points_on_one_piece_place_the_next_one_chained_from_it(world) -> None:  # type: ignore[no-untyped-def]
    """Far from the entrance, up a look-alike aisle, SfM breaks twice. The first piece has no
    anchor and waits for points; the second, searched over the whole floor, waits too (or, with
    the look-alike margin taken on coarse poses as before 2026-12-20, lands in another aisle 5.4 m
    off). Once the admin places the first piece with two clicks, the second is searched again
    chained from it (as the store page does) and lands where the cart was."""
    from backend.domain.placement import set_points
    from backend.domain.planfit import rechain_after

    spec, planner, grids, rend = world
    doc, pieces, truths = broken_aisle_run(spec, planner, grids, rend)

    def error(i: int) -> float:
        return _placed_error(doc, pieces, truths, i)

    assert doc["pieces"][0]["status"] == "needs points", doc["pieces"][0]["candidate"]
    # the whole-floor search put the second piece in a look-alike aisle (or left it waiting)
    assert doc["pieces"][1]["placement"] is None or error(1) > 2.0
    fr = pieces[0].frames
    set_points(doc, "run.0", [(int(fr[k]), *truths[0][k]) for k in (0, len(fr) - 1)], spec)
    assert rechain_after(doc, "run.0", grids) == ["run.1"]
    placed = doc["pieces"][1]["placement"]
    assert placed["method"] == "chain" and placed["chained_from"] == "run.0", placed
    assert error(1) < 0.15, error(1)
    # a piece the admin placed is never moved by a chain from an earlier one
    set_points(doc, "run.1", [(int(f), *truths[1][k]) for k, f in enumerate(pieces[1].frames)])
    assert rechain_after(doc, "run.0", grids) == []
    assert doc["pieces"][1]["placement"]["method"] == "points"


def test_the_admins_points_on_a_later_piece_place_the_one_before_it_too(world) -> None:  # type: ignore[no-untyped-def]
    """The same broken aisle run, but the admin places the second piece first (the store page
    lets them start anywhere). The first piece, waiting for points, is searched again backwards
    from it (its last keyframe near where the second piece starts) and lands where the cart was;
    when the admin then moves the second piece elsewhere, the first follows it."""
    from backend.domain.placement import set_points
    from backend.domain.planfit import rechain_after

    spec, planner, grids, rend = world
    doc, pieces, truths = broken_aisle_run(spec, planner, grids, rend)

    def error(i: int) -> float:
        return _placed_error(doc, pieces, truths, i)

    assert doc["pieces"][0]["placement"] is None, "the first piece waits for points"
    fr = pieces[1].frames
    set_points(doc, "run.1", [(int(fr[k]), *truths[1][k]) for k in (0, len(fr) - 1)], spec)
    assert rechain_after(doc, "run.1", grids) == ["run.0"]
    placed = doc["pieces"][0]["placement"]
    assert placed["method"] == "chain-back" and placed["chained_from"] == "run.1", placed
    assert error(0) < 0.15, error(0)

    # the admin's points on the second piece were wrong: 3 m across, into the next aisle. The
    # first piece follows it (searched again from the moved piece), where it fits the plan too
    set_points(doc, "run.1", [(int(fr[k]), *(truths[1][k] + [3.0, 0.0])) for k in (0, len(fr) - 1)])
    assert rechain_after(doc, "run.1", grids) == ["run.0"]
    assert doc["pieces"][0]["placement"]["chained_from"] == "run.1" and error(0) > 2.0


def _pitched_sub(n: int, pitch_deg: np.ndarray, flip: int, far: int, far_m: float) -> SubModel:
    """Cameras driving along x at 0.1 units a keyframe (depth scale 2: 0.2 m), facing +x, each
    pitched down by ``pitch_deg``, facing -x from keyframe ``flip`` on; keyframe ``far`` is a
    degenerate camera ``far_m`` units away along the sub-model's mean up vector."""
    Rs = []
    for i, p in enumerate(np.radians(pitch_deg)):
        s = -1.0 if i >= flip else 1.0
        f = np.array([s * np.cos(p), 0.0, -np.sin(p)])  # optical axis, tilted down by p
        down = np.array([s * np.sin(p), 0.0, -np.cos(p)])  # image down, perpendicular to it
        Rs.append(np.stack([np.cross(down, f), down, f]))
    R = np.array(Rs)
    C = np.c_[np.arange(n) * 0.1, np.zeros(n), np.zeros(n)]
    up = np.einsum("nij,i->nj", R, np.array([0.0, -1.0, 0.0])).mean(0)
    C[far] += far_m * up / np.linalg.norm(up)
    return SubModel(np.arange(n) * 3, C, R, np.full(n, 2.0), np.full(n, 50), 0.5)


def test_a_camera_far_off_along_the_floor_normal_is_cut_at_the_piece_own_scale() -> None:
    """On the egocart tours one degenerate camera passed the speed test on its whole sub-model and
    put a keyframe 121 km from the rest of its piece. One way that happens: a camera far off along
    the floor's normal hardly moves in the whole sub-model's top view, but the piece it ends up in
    (the rest cut off at a turn) has a slightly different floor plane, and in that top view it is
    kilometres from its neighbours. The same speed test at the piece's own plane and scale drops
    it (without that test this fails: a 4.6 km step)."""
    n = 60
    pitch = np.r_[np.zeros(40), np.full(20, 8.0)]  # the last 20 keyframes look down a little
    sub = _pitched_sub(n, pitch, flip=40, far=15, far_m=5e4)  # ... and are cut off at a flip
    pieces, dropped = check_and_cut("run", sub, fps=10.0)
    assert pieces, dropped
    for p in pieces:
        steps = np.linalg.norm(np.diff(p.xy, axis=0), axis=1)
        limit = 2.0 * np.diff(p.frames) / 10.0 + 0.3
        assert (steps <= limit).all(), (p.frames[np.argmax(steps - limit)], steps.max())
        assert 15 * 3 not in p.frames  # the far camera is in no piece
    assert sum(len(p.frames) for p in pieces) >= n - 10, dropped  # and little else is lost


def test_the_fast_search_chooses_the_poses_the_plain_lookups_choose(world) -> None:  # type: ignore[no-untyped-def]
    """The search's fast cost path (whole-cell gathers, the scan term only where the path term
    leaves a pose in the running) is the same search: the same costs where it computes them, the
    same poses chosen, over the whole floor and chained."""
    from backend.domain import planfit
    from worker.sim.store import aisle_centre_x

    _spec, planner, grids, rend = world
    x = aisle_centre_x(4)
    smp = drive(planner, (x, 6.0), np.pi / 2, [[(x, 11.0)]])
    _truth, lxy, luv, depths = _piece(smp, rend, th=2.5, shift=(-3.0, 4.0))
    scan = scan_points(lxy, luv, depths, CAM)

    def both() -> list[Any]:
        return [
            planfit.search(grids, lxy, scan, None, 0.0, "search"),
            planfit.search(grids, lxy, scan, (x + 0.3, 5.8), 2.0, "chain", (1.7, 0.6), luv[0]),
        ]

    with planfit.reference_costs():
        plain = both()
    fast = both()
    for a, b in zip(plain, fast, strict=True):
        assert np.array_equal(a.R, b.R) and np.array_equal(a.t, b.t), (a, b)
        assert (a.cost, a.margin) == (b.cost, b.margin)
    rng = np.random.default_rng(1)
    P, S = planfit._sub(lxy, 60), planfit._sub(scan, 300)
    S = np.r_[S, [[4e8, -4e8], [np.nan, 1.0]]]  # a point kilometres off (int32 cells) and a NaN
    gx, gy = grids.grid.centres()
    ox, oy = gx[::8, ::8].ravel(), gy[::8, ::8].ravel()  # free or not, on the plan or off it
    for _ in range(20):
        R = planfit._rot(rng.uniform(0, 2 * np.pi))
        tx, ty = ox + rng.uniform(-9, 9), oy + rng.uniform(-9, 9)
        with np.errstate(invalid="ignore"):  # the plain lookups cast the NaN, as they always did
            full = planfit._costs(grids, P @ R.T, S @ R.T, tx, ty)[0]
        best = planfit._best_costs(grids, P @ R.T, S @ R.T, tx, ty, 3)
        known = np.isfinite(best)
        assert np.array_equal(best[known], full[known])
        assert np.array_equal(
            np.argsort(full, kind="stable")[:3], np.argsort(best, kind="stable")[:3]
        )


def test_the_bench_admin_who_starts_with_the_longest_piece_gets_the_one_before_it_chained_back(
    world,
) -> None:  # type: ignore[no-untyped-def]
    """`egocart bench onboarding`'s admin stand-in, ``longest_first``: on the broken aisle run
    with its first piece cut short, the admin clicks the longer second piece first, and the first
    is placed by the backward walk from it (no clicks of its own); in time order the first piece
    is clicked and the second is chained forward from it."""
    from worker.mapping.bench import click_stand_in

    spec, planner, grids, rend = world
    doc, pieces, truths = broken_aisle_run(spec, planner, grids, rend)
    first = doc["pieces"][0]
    keep = len(first["frames"]) * 2 // 3  # the last two thirds: shorter than the second piece
    for k in ("frames", "xy", "uv"):
        first[k] = first[k][-keep:]
    assert len(first["frames"]) < len(doc["pieces"][1]["frames"])
    n = int(max(int(p.frames[-1]) for p in pieces)) + 1
    tx, ty = np.full(n, np.nan), np.full(n, np.nan)
    for p, t in zip(pieces, truths, strict=True):
        tx[p.frames], ty[p.frames] = t[:, 0], t[:, 1]
    truth = {"run": {"x": tx, "y": ty}}
    for d in doc["pieces"]:  # both wait for the admin, as the whole-floor search may leave them
        d["placement"], d["status"] = None, "needs points"

    by_time = copy.deepcopy(doc)
    clicks, _again = click_stand_in(by_time, truth, spec, 0, order="time")
    methods = [d["placement"]["method"] for d in by_time["pieces"]]
    assert (clicks, methods) == (3, ["points", "chain"]), (clicks, methods)

    clicks, again = click_stand_in(doc, truth, spec, 0, order="longest")
    methods = [d["placement"]["method"] for d in doc["pieces"]]
    assert (clicks, methods, again) == (3, ["chain-back", "points"], ["run.0"]), methods
    assert _placed_error(doc, pieces, truths, 0) < 0.3


def _up_an_aisle(world, aisle: int, gap: int):  # type: ignore[no-untyped-def]
    """A run from the entrance up an aisle of the demo store, SfM broken once 1.5 m into the
    aisle for ``gap`` keyframes (0.4 s each): two pieces in turned frames, their true paths and
    the depth the camera saw."""
    from worker.sim.store import aisle_centre_x

    spec, planner, _grids, rend = world
    x = aisle_centre_x(aisle)
    smp = drive(planner, spec.entrance, np.pi / 2, [[(1.45, 4.5), (x, 4.5), (x, 16.0)]])
    inside = np.nonzero((np.abs(smp["x"] - x) < 0.1) & (smp["y"] > 5.5))[0]
    cut = int(inside[np.argmax(smp["y"][inside] > 7.0)])
    return run_pieces(smp, rend, [(0, cut), (cut + gap, len(smp["x"]))], [0.3, -1.0])


def test_a_piece_chained_across_a_long_gap_is_judged_against_refined_look_alikes(world) -> None:  # type: ignore[no-untyped-def]
    """A run from the entrance up aisle 3, SfM broken for 4.4 s in the aisle: the next piece is
    searched about 6 m around where the cart was, with any heading, among look-alike aisles. Its
    look-alike margin is taken over refined alternatives, as the whole-floor search's is (on the
    crosswise layout a coarse margin of 0.041 let such a piece into the neighbouring aisle); a
    piece placed is placed right."""
    from worker.mapping.pipeline import place_run

    spec, _planner, grids, _rend = world
    pieces, truths, depth_of = _up_an_aisle(world, 3, 11)

    def second(fair_radius_m: float) -> tuple[bool, float, float]:
        rules = PlacementRules(fair_radius_m=fair_radius_m)
        res = place_run(spec, grids, pieces, depth_of, 10.0, CAM, rules=rules)
        assert res[0][1], res[0]  # the first piece, from the entrance
        pl, ok = res[1]
        assert pl is not None and pl.method == "chain", pl
        placed, _ = pl.apply(pieces[1].xy, pieces[1].uv)
        return ok, float(np.median(np.linalg.norm(placed - truths[1], axis=1))), pl.margin

    ok, err, margin = second(PlacementRules().fair_radius_m)  # the product's rule
    assert not (ok and err > 0.5), (ok, err, margin)
    _ok, _err, coarse = second(float("inf"))  # the rule before: the coarse margin
    assert margin < coarse, (margin, coarse)


def test_points_that_do_not_fit_a_pieces_path_place_nothing_and_chain_nothing(world) -> None:  # type: ignore[no-untyped-def]
    """The broken aisle run, but SfM got the first piece's path wrong: it comes out 1.5 times too
    long (a wrong depth scale; on a random layout such pieces were most of the pieces placed in
    the neighbouring aisle). The admin's two clicks at its true ends cannot both fit it. The
    points place nothing: the piece keeps waiting, with their fit kept as its candidate and
    marked, and the piece after it is not chained from it. The same clicks on the true path place
    the piece and chain the next one, and a later good click clears the mark."""
    from backend.domain.placement import POINTS_MAX_RESIDUAL_M, misfit, misfit_text, set_points
    from backend.domain.planfit import rechain_after

    spec, planner, grids, rend = world
    doc, pieces, truths = broken_aisle_run(spec, planner, grids, rend)
    good = copy.deepcopy(doc)
    d0 = doc["pieces"][0]
    xy = np.asarray(d0["xy"])
    d0["xy"] = (xy[0] + 1.5 * (xy - xy[0])).tolist()
    fr = pieces[0].frames
    ends = [(int(fr[k]), *truths[0][k]) for k in (0, len(fr) - 1)]
    before = copy.deepcopy(doc["pieces"][1])

    d = set_points(doc, "run.0", ends, spec)
    assert misfit(d) and d["placement"] is None and d["status"] == "needs points", d["candidate"]
    assert d["candidate"]["residual_m"] > POINTS_MAX_RESIDUAL_M
    assert d["candidate"]["method"] == "points" and len(d["candidate"]["points"]) == 2
    assert "re-record" in misfit_text(d)
    assert rechain_after(doc, "run.0", grids) == []
    assert doc["pieces"][1] == before

    d = set_points(good, "run.0", ends, spec)
    assert not misfit(d) and d["status"] == "placed"
    assert d["placement"]["residual_m"] < POINTS_MAX_RESIDUAL_M / 2
    assert rechain_after(good, "run.0", grids) == ["run.1"]

    # the admin clicks the misfit piece again, on points its path does fit: placed, unmarked
    pl = good["pieces"][0]["placement"]
    at = np.asarray(d0["xy"]) @ np.asarray(pl["R"]).T + np.asarray(pl["t"])
    d = set_points(doc, "run.0", [(int(fr[0]), *at[0]), (int(fr[-1]), *at[-1])], spec)
    assert d["status"] == "placed" and not misfit(d), d["candidate"]
    assert d["placement"]["residual_m"] < 0.01


def test_a_chained_piece_that_still_fits_the_plan_poorly_waits_for_the_admin(world) -> None:  # type: ignore[no-untyped-def]
    """SfM stretched the last two thirds of a piece up aisle 2 by 1.7 (scale creep), so no pose
    fits its path well. Chained from the entrance piece, its best pose still passed the look-alike
    test, with its median keyframe about a metre off. A chained pose that fits the plan worse than
    ``CHAIN_MAX_COST`` now waits for the admin, whatever its margin, and the piece before it is
    unchanged."""
    from backend.domain.planfit import CHAIN_MAX_COST
    from worker.mapping.pipeline import place_run

    spec, _planner, grids, _rend = world
    pieces, truths, depth_of = _up_an_aisle(world, 2, 2)
    b = pieces[1]
    k = len(b.xy) // 3
    b.xy[k:] = b.xy[k] + (b.xy[k:] - b.xy[k]) * 1.7

    def place(chain_max_cost: float) -> tuple[bool, bool, float, float]:
        res = place_run(
            spec, grids, pieces, depth_of, 10.0, CAM,
            rules=PlacementRules(chain_max_cost=chain_max_cost),
        )  # fmt: skip
        pl, ok = res[1]
        assert pl is not None and pl.method == "chain", pl
        placed, _ = pl.apply(b.xy, b.uv)
        return res[0][1], ok, pl.cost, float(np.median(np.linalg.norm(placed - truths[1], axis=1)))

    first, ok, cost, err = place(float("inf"))  # the rule before
    assert first and ok and cost > CHAIN_MAX_COST and err > 0.7, (ok, cost, err)
    first, ok, cost, _err = place(CHAIN_MAX_COST)  # the product's rule
    assert first and not ok, cost


def _heading_error_deg(d: dict[str, Any], luv: np.ndarray, true_uv: np.ndarray) -> float:
    R = np.asarray(d["placement"]["R"])
    uv = luv @ R.T
    a = (uv[:, 0] + 1j * uv[:, 1]) / (true_uv[:, 0] + 1j * true_uv[:, 1])
    return float(np.degrees(np.abs(np.angle(a))).mean())


def test_the_plan_turns_a_short_piece_the_admins_clicks_turned(world) -> None:  # type: ignore[no-untyped-def]
    """A 1.2 m piece up an aisle, clicked at its ends and middle, each click 0.2 m to one side
    of the truth (first left, last right, as a hand on a plan does): the clicks' own fit turns the
    piece by about 20 deg. The plan (the depth on both shelves) turns it back within a few
    degrees while the clicks stay within their tolerance; exact clicks on a long piece are left
    where they put it."""
    from dataclasses import replace

    from backend.domain.placement import set_points
    from backend.domain.planfit import POINTS_SETTLE_M, RULES, settle_points
    from worker.mapping.pipeline import piece_doc
    from worker.sim.store import aisle_centre_x

    spec, planner, grids, rend = world
    x = aisle_centre_x(4)
    smp = drive(planner, (x, 6.0), np.pi / 2, [[(x, 7.3)]])
    truth, lxy, luv, depths = _piece(smp, rend, th=0.8, shift=(3.0, 1.0))
    frames = np.arange(len(lxy)) * 4
    piece = Piece("run", frames, lxy, luv, 1.0)
    doc = {
        "runs": [{"run_id": "run", "fps": 10.0, "n_frames": int(frames[-1]) + 1}],
        "pieces": [
            piece_doc("run.0", piece, 10.0, None, False, scan_points(lxy, luv, depths, CAM))
        ],
    }
    true_uv = np.c_[smp["u"], smp["v"]]
    idx = [0, len(lxy) // 2, len(lxy) - 1]
    side = [(-0.2, 0.0), (0.0, 0.0), (0.2, 0.0)]  # across the aisle (it runs along y)
    pairs = [
        (int(frames[i]), truth[i][0] + sx, truth[i][1] + sy)
        for i, (sx, sy) in zip(idx, side, strict=True)
    ]

    plain = copy.deepcopy(doc)
    d = set_points(plain, "run.0", pairs, spec)
    settle_points(d, grids, replace(RULES, points_settle_m=0.0))  # the clicks' fit as it is
    before = _heading_error_deg(d, luv, true_uv)
    assert before > 12, before
    assert d["placement"].get("settled") is None

    d = set_points(doc, "run.0", pairs, spec)
    settle_points(d, grids, spec=spec)
    pl = d["placement"]
    after = _heading_error_deg(d, luv, true_uv)
    assert after < 4, (before, after, pl["settled"])
    assert pl["settled"]["turn_deg"] != 0 and pl["residual_m"] <= POINTS_SETTLE_M
    placed = lxy @ np.asarray(pl["R"]).T + np.asarray(pl["t"])
    assert np.linalg.norm(placed - truth, axis=1).mean() < 0.15
    assert pl["cost"] is not None and pl["scan_m"] <= 0.22 and pl["blocked_frac"] == 0
    settle_points(d, grids)  # scoring it again does not move it again
    assert d["placement"]["R"] == pl["R"] and d["placement"]["t"] == pl["t"]

    # a long piece, clicked exactly: the plan has nothing to add to the points
    smp = drive(planner, (x, 6.0), np.pi / 2, [[(x, 12.0)]])
    truth, lxy, luv, depths = _piece(smp, rend, th=-0.5, shift=(0.0, 2.0))
    frames = np.arange(len(lxy)) * 4
    long_doc = {
        "runs": doc["runs"],
        "pieces": [
            piece_doc(
                "run.0", Piece("run", frames, lxy, luv, 1.0), 10.0, None, False,
                scan_points(lxy, luv, depths, CAM),
            )
        ],
    }  # fmt: skip
    ends = [(int(frames[i]), *truth[i]) for i in (0, len(lxy) - 1)]
    d = set_points(long_doc, "run.0", ends, spec)
    settle_points(d, grids)
    placed = lxy @ np.asarray(d["placement"]["R"]).T + np.asarray(d["placement"]["t"])
    assert np.linalg.norm(placed - truth, axis=1).mean() < 0.06
    assert _heading_error_deg(d, luv, np.c_[smp["u"], smp["v"]]) < 1.0


def test_of_poses_the_plan_cannot_tell_apart_the_one_nearest_the_anchor_is_taken(world) -> None:  # type: ignore[no-untyped-def]
    """Of the refined poses of distinct places that cost at most ``tie_cost`` more than the
    cheapest, a chained search takes the one whose start is nearest where the previous piece
    ended (``tie_pose``), whichever the coarse lattice ranked first; a pose that fits clearly
    better wins wherever the anchor is. (The demo store's aisles show their ends to the depth
    scan, so a shift along one costs more here than along the seed-15 layout's back corridor,
    where a 2.8 m shift cost 0.0002 more than the truth: the tolerance is widened to match.)"""
    from backend.domain.planfit import _places, _refine, _rot, score_pose, tie_pose
    from worker.sim.store import aisle_centre_x

    _spec, planner, grids, rend = world
    x = aisle_centre_x(2)
    smp = drive(planner, (x, 6.5), np.pi / 2, [[(x, 9.5)]])
    truth, lxy, luv, depths = _piece(smp, rend, th=0.0, shift=(0.0, 0.0))
    scan = scan_points(lxy, luv, depths, CAM)
    true_t = truth[0] - lxy[0]
    shifted_t = true_t + np.array([0.0, 2.0])  # 2 m further up the aisle
    c_true = score_pose(grids, lxy, scan, np.eye(2), true_t)[0]
    c_shift = score_pose(grids, lxy, scan, np.eye(2), shifted_t)[0]
    assert c_true < c_shift < c_true + 0.2, (c_true, c_shift)
    coarse = [(c_shift, 0.0, *shifted_t), (c_true, 0.0, *true_t)]  # the shifted one ranked first
    best = _refine(grids, lxy, scan, *coarse[0])
    W_best = lxy @ _rot(best[1]).T + np.array(best[2:])
    cands = [best, *(_refine(grids, lxy, scan, *c) for c in _places(lxy, coarse, W_best))]
    assert len(cands) == 2  # the true pose is another place than the refined shifted one

    def start(anchor: np.ndarray, tie_cost: float) -> np.ndarray:
        th, tx, ty = tie_pose(lxy, cands, tuple(anchor), tie_cost)
        return _rot(th) @ lxy[0] + np.array([tx, ty])

    up = truth[0] + np.array([0.0, 2.1])
    assert np.linalg.norm(start(truth[0], 0.2) - truth[0]) < 0.3
    assert np.linalg.norm(start(up, 0.2) - (truth[0] + [0.0, 2.0])) < 0.3
    # a tolerance below the cost gap: the true pose, though the anchor is up the aisle
    assert np.linalg.norm(start(up, 0.5 * (c_shift - c_true)) - truth[0]) < 0.3
