"""`egocart bench clicks`: what an admin waits for when placing a piece on the store page.

A click on the store page is ``POST /api/stores/{id}/mapping/pieces/{piece}/points``: the API
finds the placement file holding the piece, fits the piece to the admin's points, scores it on
the plan and searches the later and earlier pieces of its run again chained from it
(``backend.mapping.service.after_admin``), then writes the file back. This bench makes the same
clicks both ways, in one run:

* **through the API**: a real ``egocart serve`` process on loopback, on a temporary data folder
  (SQLite, the store made from ``--data``'s store.json, one mapped video per run holding that
  run's pieces as a finished `map` job leaves them), signed in as an admin, over HTTP;
* **in process**: the same service function on the same document, without HTTP, the database or
  the file (the baseline the placement bench times).

The pieces start as the product's search places them (``--placement``'s runs placed again from
scratch). The clicks are the bench's admin stand-in's: every piece left waiting, in time order,
gets 3 keyframes' true position plus 0.2 m of noise (seeded, the same both ways); a piece the
chained search placed meanwhile gets none. Both ways must end with the same poses.
"""

from __future__ import annotations

import copy
import json
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import click
import numpy as np

Click = tuple[str, list[list[float]]]


def in_process(
    doc: dict[str, Any], spec: Any, truth: dict[str, dict[str, np.ndarray]], seed: int
) -> tuple[list[Click], list[float], dict[str, Any]]:
    """The admin stand-in's clicks on ``doc`` with the API's own function, no HTTP: (clicks
    made, seconds each, the document after them)."""
    from backend.mapping.service import after_admin
    from worker.mapping.bench import stand_in_points
    from worker.mapping.doc import set_points

    doc = copy.deepcopy(doc)
    rng = np.random.default_rng(seed)
    clicks: list[Click] = []
    secs: list[float] = []
    done: set[str] = set()
    while True:
        waiting = [
            d
            for d in sorted(doc["pieces"], key=lambda d: (d["run_id"], int(d["frames"][0])))
            if d["status"] != "placed" and d["id"] not in done
        ]
        if not waiting:
            return clicks, secs, doc
        d = waiting[0]
        done.add(d["id"])
        points = stand_in_points(d, truth, rng)
        pairs = [list(p) for p in points]  # as the page posts them
        t0 = time.perf_counter()
        set_points(doc, d["id"], points, spec)
        after_admin(doc, d["id"], spec)
        secs.append(time.perf_counter() - t0)
        clicks.append((d["id"], pairs))


def _serve(data_dir: Path, spec: Any, doc: dict[str, Any]) -> tuple[subprocess.Popen[bytes], str]:
    """A store with one mapped video per run of ``doc``, an admin, and the API serving them."""
    from backend.loadtest.bench import serve_on_loopback

    click_store(data_dir, spec, doc)
    return serve_on_loopback(data_dir, "--no-migrate")


def click_store(data_dir: Path, spec: Any, doc: dict[str, Any], database_url: str = "") -> Any:
    """A data folder with the store, an admin (bench-admin) and one mapped video per run of
    ``doc`` (its pieces in the video's placement file), as the map job leaves them; its Settings
    (metadata in ``database_url``; empty: SQLite in the folder)."""
    import hashlib

    from backend.accounts.models import Role
    from backend.accounts.service import create_user
    from backend.core.settings import Settings
    from backend.db.migrate import upgrade
    from backend.db.session import session_scope
    from backend.mapping.models import MappingState, MappingVideo
    from backend.mapping.service import placement_file
    from backend.stores.service import upsert_store

    settings = Settings(data_dir=data_dir, database_url=database_url)
    settings.ensure_dirs()
    upgrade(settings.sqlalchemy_url)
    with session_scope(settings.sqlalchemy_url) as db:
        create_user(db, username="bench-admin", password="bench-admin-pw", role=Role.admin)
        upsert_store(db, spec=spec, stores_root=settings.stores_dir, source_dir=None)
        for run in doc["runs"]:
            name = f"{run['run_id']}.mp4"
            mv = MappingVideo(
                store_id=spec.slug,
                sha256=hashlib.sha256(name.encode()).hexdigest(),
                size_bytes=1,
                original_name=name,
                storage_path=f"mapping/{spec.slug}/{name}",
                state=MappingState.mapped.value,
            )
            db.add(mv)
            db.flush()
            one = {
                **doc,
                "runs": [run],
                "pieces": [d for d in doc["pieces"] if d["run_id"] == run["run_id"]],
                "unplaced_spans": [
                    u for u in doc["unplaced_spans"] if u["run_id"] == run["run_id"]
                ],
            }
            f = placement_file(settings, mv)
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_text(json.dumps(one))
    return settings


def through_api(
    data_dir: Path, spec: Any, doc: dict[str, Any], clicks: list[Click]
) -> tuple[list[float], dict[str, Any]]:
    """The same clicks over HTTP: (seconds each, the placement files' pieces after them)."""
    import httpx

    from backend.core.settings import Settings
    from backend.mapping.service import mapping_dir

    proc, url = _serve(data_dir, spec, doc)
    try:
        with httpx.Client(base_url=url, timeout=600) as c:
            r = c.post(
                "/api/auth/login", json={"username": "bench-admin", "password": "bench-admin-pw"}
            )
            r.raise_for_status()
            csrf = {"X-CSRF-Token": r.json()["csrf_token"]}
            secs = []
            for pid, pairs in clicks:
                t0 = time.perf_counter()
                r = c.post(
                    f"/api/stores/{spec.slug}/mapping/pieces/{pid}/points",
                    json={"pairs": pairs},
                    headers=csrf,
                )
                secs.append(time.perf_counter() - t0)
                if r.status_code != 200:
                    raise click.ClickException(f"{pid}: {r.status_code} {r.text[:300]}")
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    folder = mapping_dir(Settings(data_dir=data_dir, database_url=""), spec.slug)
    pieces = [
        d
        for f in sorted(folder.glob("*.placement.json"))
        for d in json.loads(f.read_text())["pieces"]
    ]
    return secs, {"pieces": pieces}


def _ms(secs: list[float]) -> dict[str, float]:
    if not secs:
        return {}
    return {
        "first": round(1000 * secs[0], 1),
        "median": round(1000 * statistics.median(secs), 1),
        "max": round(1000 * max(secs), 1),
        "total_s": round(sum(secs), 2),
    }


@click.command("clicks")
@click.option(
    "--data", type=click.Path(path_type=Path, file_okay=False, exists=True), required=True,
    help="A generated store: its store.json, and the hidden truth the clicks come from.",
)  # fmt: skip
@click.option(
    "--placement", type=click.Path(path_type=Path, dir_okay=False, exists=True), required=True,
    help="A placement file kept by `egocart bench onboarding --keep` (placed again from scratch).",
)  # fmt: skip
@click.option("--runs", default="", help="Only these run ids (comma-separated).")
@click.option("--seed", default=0, show_default=True)
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False), default=None)
def bench_clicks(data: Path, placement: Path, runs: str, seed: int, json_out: Path | None) -> None:
    """Seconds per admin click on the store page through the API (HTTP, database, placement
    file) against the same function in process, and whether both end with the same poses."""
    from backend.domain.spec import StoreSpec
    from worker.mapping.placement_bench import _same
    from worker.sim.truth import mapping_truth
    from worker.sweeps.chain_placement import only_runs, replace_doc

    spec = StoreSpec.load(data / "store.json")
    doc = replace_doc(spec, only_runs(json.loads(placement.read_text()), runs))
    truth = mapping_truth(data)  # the stand-in's clicks only
    load0 = os.getloadavg()[0]
    clicks, local_s, local_doc = in_process(doc, spec, truth, seed)
    with tempfile.TemporaryDirectory(prefix="egocart-bench-clicks-") as tmp:
        api_s, api_doc = through_api(Path(tmp), spec, doc, clicks)
    by_id = {d["id"]: d.get("placement") for d in api_doc["pieces"]}
    ids = [d["id"] for d in local_doc["pieces"]]
    same = _same([d.get("placement") for d in local_doc["pieces"]], [by_id.get(i) for i in ids])
    out = {
        "store": str(data),
        "runs": [r["run_id"] for r in doc["runs"]],
        "pieces": len(doc["pieces"]),
        "clicks": len(clicks),
        "in_process_ms": _ms(local_s),
        "through_api_ms": _ms(api_s),
        "api_over_in_process": round(sum(api_s) / max(1e-9, sum(local_s)), 2),
        "same_poses": f"{same}/{len(ids)}",
        "load": [round(load0, 2), round(os.getloadavg()[0], 2)],
    }
    click.echo(json.dumps(out, indent=1))
    if json_out is not None:
        json_out.write_text(json.dumps(out, indent=1) + "\n")
