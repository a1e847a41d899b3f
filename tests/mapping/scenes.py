"""Drives and mapped pieces built from exact geometry (no SfM), shared by the mapping tests."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from backend.domain.spec import StoreSpec
from worker.mapping.camera import Intrinsics
from worker.mapping.checks import Piece
from worker.mapping.placement import PlanGrids
from worker.sim.paths import Planner, Track, drive_waypoints
from worker.sim.render import Renderer

CAM = Intrinsics()


def drive(planner: Planner, start: tuple[float, float], heading: float, legs) -> dict:  # type: ignore[no-untyped-def]
    tr = Track()
    tr.start(start, heading)
    for leg in legs:
        drive_waypoints(planner, tr, leg, 0.8)
    t = np.arange(0.05, tr.duration, 0.4)
    return tr.sample(t)


def run_pieces(smp: dict, rend: Renderer, cuts: list[tuple[int, int]], turns: list[float]):  # type: ignore[no-untyped-def]
    """Pieces of one run from one drive: samples [a, b) per cut, each in its own turned frame,
    with the depth the camera saw at each keyframe (frames at 10 fps, samples 0.4 s apart)."""
    xy = np.c_[smp["x"], smp["y"]]
    uv = np.c_[smp["u"], smp["v"]]
    frames = np.round(smp["t"] * 10).astype(np.int64) if "t" in smp else np.arange(len(xy)) * 4
    depth = {
        int(f): rend.render(x, y, u, v)[1] for f, (x, y), (u, v) in zip(frames, xy, uv, strict=True)
    }
    pieces, truths = [], []
    for (a, b), th in zip(cuts, turns, strict=True):
        c, s = np.cos(th), np.sin(th)
        R = np.array([[c, -s], [s, c]])
        pieces.append(Piece("run", frames[a:b], (xy[a:b] - xy[a]) @ R.T, uv[a:b] @ R.T, 1.0))
        truths.append(xy[a:b])
    return pieces, truths, depth.get


_BROKEN: dict[str, Any] = {}


def broken_aisle_run(
    spec: StoreSpec, planner: Planner, grids: PlanGrids, rend: Renderer
) -> tuple[dict[str, Any], list[Piece], list[np.ndarray]]:
    """A run from the entrance up aisle 3 whose reconstruction broke twice: two pieces far from
    the entrance, 0.3 s apart, as a placement document (``piece_doc``, with their depth scans),
    placed by the worker's rules; with the pieces and their true paths. A fresh copy each call."""
    from worker.mapping.pipeline import piece_doc, place_run
    from worker.sim.store import aisle_centre_x

    if "doc" not in _BROKEN:
        x = aisle_centre_x(3)
        smp = drive(planner, spec.entrance, np.pi / 2, [[(1.45, 4.5), (x, 4.5), (x, 12.9)]])
        inside = np.nonzero((np.abs(smp["x"] - x) < 0.1) & (smp["y"] > 5.5))[0]
        a, b = int(inside[0]), int(inside[-1])
        m = (a + b) // 2
        pieces, truths, depth_of = run_pieces(smp, rend, [(a, m), (m + 3, b)], [0.4, -1.1])
        scans: list[np.ndarray | None] = []
        res = place_run(spec, grids, pieces, depth_of, 10.0, CAM, scans=scans)
        _BROKEN["doc"] = {
            "version": 1,
            "store_id": spec.slug,
            "runs": [{"run_id": "run", "fps": 10.0}],
            "pieces": [
                piece_doc(f"run.{i}", p, 10.0, pl, ok, sc)
                for i, (p, (pl, ok), sc) in enumerate(zip(pieces, res, scans, strict=True))
            ],
            "unplaced_spans": [],
        }
        _BROKEN["pieces"], _BROKEN["truths"] = pieces, truths
    return copy.deepcopy(_BROKEN["doc"]), _BROKEN["pieces"], _BROKEN["truths"]


def demo_store_with_mapped_video(settings: Any, doc: dict[str, Any], name: str) -> None:
    """Users, the demo store, and one mapped video of it whose placement file is ``doc`` (what a
    finished `map` job leaves), for the API tests of the store page's corrections."""
    import hashlib
    import json

    from backend.db.session import session_scope
    from backend.mapping.models import MappingState, MappingVideo
    from backend.mapping.service import placement_file
    from backend.stores.service import upsert_store
    from tests.accounts.helpers import make_users
    from worker.sim.store import build_demo_store

    make_users(settings)
    with session_scope(settings.sqlalchemy_url) as db:
        upsert_store(db, spec=build_demo_store(), stores_root=settings.stores_dir, source_dir=None)
        mv = MappingVideo(
            store_id="demo",
            sha256=hashlib.sha256(name.encode()).hexdigest(),
            size_bytes=1,
            original_name=name,
            storage_path=f"mapping/demo/{name}",
            state=MappingState.mapped.value,
        )
        db.add(mv)
        db.flush()
        f = placement_file(settings, mv)
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_text(json.dumps(doc))
