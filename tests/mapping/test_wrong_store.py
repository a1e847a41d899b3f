"""A mapping video of another store, uploaded to this one, trains nothing by itself: its pieces
fit this plan's free space and shelves for too little of their path, so what the search placed is
taken back and waits for the admin, and the run says how much fitted. A video of this store, look-
alike aisles and all, fits."""

from __future__ import annotations

import numpy as np

from backend.domain.planfit import MIN_PLAN_FIT, judge_plan_fit
from tests.mapping.scenes import CAM, broken_aisle_run, drive, run_pieces
from worker.mapping.pipeline import piece_doc, place_run
from worker.mapping.placement import PlanGrids
from worker.sim.geometry import is_free
from worker.sim.paths import Planner
from worker.sim.render import Renderer
from worker.sim.store import build_demo_store, build_store


def test_a_video_of_another_store_is_not_taken_for_this_ones() -> None:
    here = build_demo_store()
    grids = PlanGrids.for_spec(here)
    # the cart drives the crosswise store: in at its entrance, along the front and down an aisle
    other, _params = build_store("crosswise", 0)
    assert other.entrance is not None
    planner = Planner(other)
    rng = np.random.default_rng(3)
    free = [
        p
        for p in (
            tuple(rng.uniform([2, 2], [other.width_m - 2, other.height_m - 2])) for _ in range(400)
        )
        if is_free(other, p[0], p[1], 0.6)
    ]
    far = max(free, key=lambda p: np.hypot(p[0] - other.entrance[0], p[1] - other.entrance[1]))
    smp = drive(planner, other.entrance, np.pi / 2, [[far]])
    n = len(smp["x"])
    cuts = [(0, n // 3), (n // 3 + 2, 2 * n // 3), (2 * n // 3 + 2, n)]
    pieces, _truths, depth_of = run_pieces(smp, Renderer(other, 320, 240), cuts, [0.5, -1.0, 2.0])
    scans: list = []
    res = place_run(here, grids, pieces, depth_of, 10.0, CAM, scans=scans)
    docs = [
        piece_doc(f"run.{i}", p, 10.0, pl, ok, sc)
        for i, (p, (pl, ok), sc) in enumerate(zip(pieces, res, scans, strict=True))
    ]
    run: dict = {"run_id": "run", "fps": 10.0}
    judge_plan_fit(run, docs)
    assert run["fits_plan"] is False and run["plan_fit"] < MIN_PLAN_FIT, run
    assert all(d["status"] == "needs points" and d["placement"] is None for d in docs)

    # this store's own broken run through a look-alike aisle fits, waiting piece and all
    doc, _p, _t = broken_aisle_run(here, Planner(here), grids, Renderer(here, 320, 240))
    own: dict = {"run_id": "run", "fps": 10.0}
    judge_plan_fit(own, doc["pieces"])
    assert own["fits_plan"] is True and own["plan_fit"] >= 0.9, own
