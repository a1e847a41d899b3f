"""End to end: the demo store's ground-truth sessions give back their own dwell and transitions.

The simulator writes, beside each session's trajectory, the seconds per zone (each frame owns the
time until the next) and the zone visit sequence. Ingested and queried with no pass-through
threshold, the analytics must reproduce them; the only difference allowed is the final frame,
which owns the time until the video's end in the simulator and 0 s here (the trajectory does
not carry the video's end).
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest

from backend.analytics.db import AnalyticsDB
from backend.analytics.dwell import dwell
from backend.analytics.exports import dataset_batches
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.schemas import StoreGeometry
from backend.analytics.transitions import transitions
from backend.domain.spec import StoreSpec
from worker.sim.generate import generate


@pytest.fixture(scope="session")
def tiny_demo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tiny-demo") / "store"
    generate(out, seed=3, preset="tiny")
    return out


def merged_sequence(visits: list[dict]) -> list[dict]:
    """Ground-truth visits inside zones, neighbours in the same zone joined (as analytics does)."""
    out: list[dict] = []
    for v in visits:
        if v["zone_id"] < 0:
            continue
        if out and out[-1]["zone_id"] == v["zone_id"]:
            continue
        out.append(v)
    return out


def test_ground_truth_sessions_reproduce_their_dwell_and_transitions(
    tiny_demo: Path, tmp_path: Path
) -> None:
    spec = StoreSpec.load(tiny_demo / "store.json")
    geometry = StoreGeometry.from_spec(spec)
    sessions = sorted((tiny_demo / "sessions").iterdir())
    assert sessions, "the tiny preset writes at least one session"
    db = AnalyticsDB(tmp_path / "analytics.duckdb")
    try:
        for sdir in sessions:
            meta = json.loads((sdir / "meta.json").read_text())
            truth_dwell = json.loads((sdir / "dwell.json").read_text())
            truth_visits = json.loads((sdir / "visits.json").read_text())
            sid = meta["session_id"]
            n = db.ingest_session(sdir / "trajectory.parquet", sid)
            assert n == meta["frame_count"]
            f = AnalyticsFilters(store_id=spec.slug, session_ids=[sid], sources=["ground_truth"])

            last = truth_visits[-1]
            last_frame_t = meta["frame_count"] and (meta["frame_count"] - 1) / meta["fps"]
            final_frame_s = meta["duration_s"] - last_frame_t
            got = {z.zone_id: z.total_s for z in dwell(db, f, geometry, min_visit_s=0.0).zones}
            for zone in truth_dwell["zones"]:
                if zone["zone_id"] < 0:
                    continue
                want = zone["seconds"] - (
                    final_frame_s if zone["zone_id"] == last["zone_id"] else 0
                )
                assert got[zone["zone_id"]] == pytest.approx(want, abs=2e-3), zone
            assert {z for z, s in got.items() if s > 0} <= {
                z["zone_id"] for z in truth_dwell["zones"]
            }

            seq = merged_sequence(truth_visits)
            assert len(seq) >= 3, "the session should cross several zones"
            visits = [
                row
                for batch in dataset_batches(db, "visits", f, geometry, min_visit_s=0.0)
                for row in batch.to_pylist()
            ]
            assert [v["zone_id"] for v in visits] == [v["zone_id"] for v in seq]
            assert [round(v["start_t"], 3) for v in visits] == [v["enter_t"] for v in seq]

            tr = transitions(db, f, geometry, min_visit_s=0.0)
            want_moves: dict[tuple[int, int], int] = {}
            for a, b in itertools.pairwise(seq):
                key = (a["zone_id"], b["zone_id"])
                want_moves[key] = want_moves.get(key, 0) + 1
            assert {(t.from_zone, t.to_zone): t.count for t in tr.transitions} == want_moves
            assert [e.zone_id for e in tr.entries] == [seq[0]["zone_id"]]
            assert [e.zone_id for e in tr.exits] == [seq[-1]["zone_id"]]
    finally:
        db.close()


def test_demo_ground_truth_sessions_show_their_frames(tiny_demo: Path, settings) -> None:  # type: ignore[no-untyped-def]
    """`make demo` registers each session's ground truth; the session list shows its frames
    (it showed 0: the reader looked for `frames`, the generator writes `frame_count`)."""
    import pyarrow.parquet as pq
    from sqlalchemy import select

    from backend.db.session import session_scope
    from backend.demo import register_demo_sessions
    from backend.sessions.models import CartSession
    from backend.stores.service import register_store_dir

    with session_scope(settings.sqlalchemy_url) as db:
        register_store_dir(db, source_dir=tiny_demo, stores_root=settings.stores_dir)
    register_demo_sessions(settings, tiny_demo)
    with session_scope(settings.sqlalchemy_url, writes=False) as db:
        rows = db.scalars(select(CartSession).where(CartSession.source == "ground_truth")).all()
        got = {r.id: (r.frames, r.trajectory_path) for r in rows}
    sessions = sorted(p for p in (tiny_demo / "sessions").iterdir() if p.is_dir())
    assert len(got) == len(sessions) > 0
    for sess in sessions:
        meta = json.loads((sess / "meta.json").read_text())
        frames, path = got[f"gt-{meta['session_id']}"]
        assert frames == meta["frame_count"] == pq.read_metadata(settings.data_dir / path).num_rows
        assert frames > 0
