"""Two admins correct two pieces of one mapping video at the same moment (the API serves clicks
on a thread pool, and may run as several processes): both corrections are in the placement file
afterwards, neither click is lost. On SQLite a click's write transaction already queued the
second one behind the first; on PostgreSQL nothing did, and the later click wrote its copy of
the file over the earlier one's."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pytest

from backend.db.session import session_scope
from backend.domain.placement import Nudge
from backend.mapping import service
from tests.mapping.scenes import broken_aisle_run
from worker.mapping.click_bench import click_store
from worker.mapping.placement import PlanGrids
from worker.sim.paths import Planner
from worker.sim.render import Renderer
from worker.sim.store import build_demo_store


@pytest.mark.parametrize("database", ["sqlite", "postgresql"])
def test_two_nudges_at_once_on_one_video_are_both_kept(
    database: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, request: pytest.FixtureRequest
) -> None:
    url = request.getfixturevalue("pg_url") if database == "postgresql" else ""
    spec = build_demo_store()
    doc, _, _ = broken_aisle_run(
        spec, Planner(spec), PlanGrids.for_spec(spec), Renderer(spec, 320, 240)
    )
    settings = click_store(tmp_path / "data", spec, doc, url)
    # each click's scoring (rescore + the chained search) is slowed, so the two clicks overlap
    # for sure: each holds the file's content it read while the other one reads and writes
    slow = service.after_admin

    def after_admin(doc: dict[str, Any], piece_id: str, spec: Any) -> dict[str, Any]:
        time.sleep(0.4)
        return slow(doc, piece_id, spec)

    monkeypatch.setattr(service, "after_admin", after_admin)
    nudges = {"run.0": Nudge(dx=0.3), "run.1": Nudge(dy=-0.2, rotate_deg=2.0)}
    start = threading.Barrier(len(nudges))
    errors: list[BaseException] = []

    def click(pid: str) -> None:
        try:
            start.wait()
            with session_scope(settings.sqlalchemy_url) as db:
                service.nudge_piece(db, settings, spec.slug, pid, nudges[pid])
        except BaseException as exc:  # reported below, in the test's thread
            errors.append(exc)

    threads = [threading.Thread(target=click, args=(pid,)) for pid in nudges]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert not errors, errors
    with session_scope(settings.sqlalchemy_url, writes=False) as db:
        pieces = {d["id"]: d for d in service.store_placement(db, settings, spec.slug)["pieces"]}
    # both pieces carry the admin's correction: the later write did not overwrite the earlier
    assert {pid: pieces[pid]["placement"]["method"] for pid in nudges} == {
        "run.0": "moved",
        "run.1": "moved",
    }
    folder = service.mapping_dir(settings, spec.slug)
    assert not list(folder.glob("*.tmp")), "no half-written copy is left beside the file"
