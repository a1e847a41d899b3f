"""An admin's click on the store page, timed through a real API process (`egocart bench clicks`):
the same points through HTTP, the database and the placement file end with the same poses as the
service function called in process, and the piece after it is placed by the chained search with
no click of its own."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tests.mapping.scenes import broken_aisle_run
from worker.mapping.click_bench import in_process, through_api
from worker.mapping.placement import PlanGrids
from worker.mapping.placement_bench import _same
from worker.sim.paths import Planner
from worker.sim.render import Renderer
from worker.sim.store import build_demo_store


def _truth(pieces: list[Any], truths: list[np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    n = max(int(p.frames[-1]) for p in pieces) + 1
    x, y = np.full(n, np.nan), np.full(n, np.nan)
    for p, t in zip(pieces, truths, strict=True):
        x[p.frames], y[p.frames] = t[:, 0], t[:, 1]
    return {"run": {"x": x, "y": y}}


def test_a_click_through_the_api_places_what_the_service_places(tmp_path: Path) -> None:
    spec = build_demo_store()
    doc, pieces, truths = broken_aisle_run(
        spec, Planner(spec), PlanGrids.for_spec(spec), Renderer(spec, 320, 240)
    )
    doc["runs"][0].update({"video": "run.mp4", "width": 320, "height": 240})
    clicks, local_s, local = in_process(doc, spec, _truth(pieces, truths), seed=0)
    # one click: the piece after the admin's is searched again chained from it
    assert [c[0] for c in clicks] == ["run.0"]
    assert len(local_s) == 1 and local_s[0] > 0
    after = {d["id"]: d for d in local["pieces"]}
    assert after["run.1"]["placement"]["chained_from"] == "run.0"

    api_s, api = through_api(tmp_path / "data", spec, doc, clicks)
    assert len(api_s) == 1 and api_s[0] > 0
    served = {d["id"]: d for d in api["pieces"]}
    assert served["run.0"]["placement"]["method"] == "points"
    ids = sorted(after)
    assert _same([after[i]["placement"] for i in ids], [served[i]["placement"] for i in ids]) == 2
