"""The `map` job: label a mapping video without poses, or accept a store's placement and train.

payload {"action": "map", "mapping_video_id": ID}: keyframes -> SfM per segment -> checks ->
placement on the floor plan; writes DATA/mapping/<store>/<id>.placement.json, state `mapped`.
payload {"action": "accept"}: the placed pieces of every mapped video -> EgoCart labels
(DATA/mapping/<store>/labels/train_set) -> train -> register and activate the model version.
"""

from __future__ import annotations

import shutil
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from backend.db.session import session_scope
from backend.mapping import service
from backend.mapping.models import MappingState, MappingVideo
from backend.stores.service import get_store_spec
from worker.jobs.context import JobContext
from worker.jobs.errors import JobFailed


def run(ctx: JobContext) -> None:
    action = ctx.job.payload.get("action", "map")
    if action == "map":
        _map(ctx)
    elif action == "accept":
        _accept(ctx)
    else:
        raise JobFailed(f"unknown map action {action!r}")


def _set_state(url: str, vid: str, state: str, **fields: Any) -> None:
    with session_scope(url) as db:
        mv = db.get(MappingVideo, vid)
        if mv is not None:
            mv.state = state
            for k, v in fields.items():
                setattr(mv, k, v)


def _map(ctx: JobContext) -> None:
    from worker.mapping.pipeline import map_runs
    from worker.threads import slot_threads_now

    settings, url = ctx.settings, ctx.settings.sqlalchemy_url
    vid = str(ctx.job.payload.get("mapping_video_id", ""))
    with session_scope(url, writes=False) as db:
        mv = db.get(MappingVideo, vid)
        if mv is None:
            raise JobFailed("the mapping video no longer exists")
        video = service.video_file(settings, mv)
        out = service.placement_file(settings, mv)
        spec = get_store_spec(db, mv.store_id)
    if not video.is_file():
        _set_state(url, vid, MappingState.failed.value, error="the video file is gone")
        raise JobFailed("the mapping video file is gone; upload it again")
    _set_state(url, vid, MappingState.mapping.value, error=None)
    work = out.parent / "work" / vid
    try:
        doc = map_runs(
            spec,
            [video],
            work,
            # the slot's cores (EGOCART_JOB_THREADS): segments are reconstructed side by side
            threads=slot_threads_now(),
            progress=lambda stage, f: ctx.progress(1 + 97 * f, stage),
        )
    except ValueError as exc:
        _set_state(url, vid, MappingState.failed.value, error=str(exc))
        raise JobFailed(str(exc)) from exc
    finally:
        shutil.rmtree(work, ignore_errors=True)
    with service.placement_lock(out):
        service.write_placement(out, doc)
    pieces = doc["pieces"]
    run = doc["runs"][0] if doc["runs"] else {}
    summary = {
        "pieces": len(pieces),
        "placed": sum(p["status"] == "placed" for p in pieces),
        "unplaced_spans": len(doc["unplaced_spans"]),
        "depth": bool(run.get("depth")),
        "plan_fit": run.get("plan_fit"),
        "fits_plan": run.get("fits_plan", True),
    }
    if not summary["fits_plan"]:
        summary["warning"] = (
            f"only {100 * (run['plan_fit'] or 0):.0f} % of this video's path fits the plan of "
            f"store {spec.slug}: is it a video of this store? Its pieces wait for your points and "
            "train nothing unless you place them."
        )
    _set_state(url, vid, MappingState.mapped.value, summary=summary)
    ctx.progress(100, "done", force=True)


def _accept(ctx: JobContext) -> None:
    from worker.localize.dataset import find_split, load_egocart_split
    from worker.localize.errors import LocalizationError
    from worker.mapping.labels import write_labels
    from worker.train.trainer import TrainConfig, train_store_model

    settings, url = ctx.settings, ctx.settings.sqlalchemy_url
    store_id = ctx.job.store_id or ""
    with session_scope(url, writes=False) as db:
        spec = get_store_spec(db, store_id)
        merged = service.merged_placement(db, settings, store_id)
    if merged is None:
        raise JobFailed("no mapped video to accept")
    labels = service.mapping_dir(settings, store_id) / "labels"
    ctx.progress(2, "labels", force=True)
    try:
        res = write_labels(merged, spec, labels)
        frames = load_egocart_split(find_split(labels, "train_set"), len(spec.zones))
    except (ValueError, LocalizationError) as exc:
        raise JobFailed(str(exc)) from exc
    version = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    out = settings.models_dir / store_id / version
    epochs = int(ctx.job.payload.get("epochs", 30))
    cfg = TrainConfig(epochs=epochs, cache_dir=settings.data_dir / "cache")
    try:
        metrics = train_store_model(
            spec, frames, out, cfg, lambda stage, f: ctx.progress(10 + 88 * f, f"train {stage}")
        )
    except LocalizationError as exc:
        raise JobFailed(str(exc)) from exc
    metrics["labels"] = {"source": "sfm", **res}
    from backend.modelversions.service import activation_by_trust, register_model_version

    with session_scope(url) as db:
        # a provisional model (too little material) never replaces a trusted one
        activate, why = activation_by_trust(db, store_id=store_id, metrics=metrics)
        metrics["activation"] = why
        register_model_version(
            db,
            store_id=store_id,
            path=str(Path(out).resolve()),
            metrics=metrics,
            version=version,
            activate=activate,
        )
    ctx.progress(100, "done" if activate else "done (not activated)", force=True)
