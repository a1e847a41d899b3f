"""Mapping videos: store them (with their depth frames), queue `map` jobs, merge the placements,
apply the admin's points, queue the accept (labels + train) job."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from functools import lru_cache
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.core.settings import Settings
from backend.domain.labels import (
    LABEL_FPS,
    MIN_TRAIN_FRAMES,
    LabelTally,
    tally_labels,
    untrusted_spans,
)
from backend.domain.placement import Nudge, misfit, misfit_text, set_points
from backend.domain.placement import nudge_piece as domain_nudge_piece
from backend.domain.planfit import PlanGrids, rechain_after, settle_points
from backend.domain.spec import StoreSpec
from backend.jobs import queue
from backend.jobs.models import Job
from backend.mapping.models import MappingState, MappingVideo
from backend.stores.models import Store
from backend.videos.service import EXTENSIONS
from backend.videos.sniff import describe_unknown, sniff_container
from backend.videos.upload import ReceivedUpload, UploadError, discard

DEPTH_NAME = re.compile(r"^(?:.*/)?(\d{1,6})\.png$")
MAX_DEPTH_FRAMES = 100_000


def mapping_dir(settings: Settings, store_id: str) -> Path:
    return settings.data_dir / "mapping" / store_id


def video_file(settings: Settings, mv: MappingVideo) -> Path:
    return settings.data_dir / mv.storage_path


def depth_dir(settings: Settings, mv: MappingVideo) -> Path:
    v = video_file(settings, mv)
    return v.with_name(f"{v.stem}_depth")


def placement_file(settings: Settings, mv: MappingVideo) -> Path:
    return mapping_dir(settings, mv.store_id) / f"{mv.id}.placement.json"


def get_store_or_error(db: Session, store_id: str) -> Store:
    store = db.get(Store, store_id)
    if store is None:
        raise UploadError(f"no store {store_id!r}", 404)
    return store


def get_mapping_video(db: Session, store_id: str, video_id: str) -> MappingVideo:
    mv = db.get(MappingVideo, video_id)
    if mv is None or mv.store_id != store_id:
        raise UploadError(f"no mapping video {video_id!r} in store {store_id!r}", 404)
    return mv


def accept_mapping_upload(
    db: Session, *, settings: Settings, upload: ReceivedUpload, store_id: str, user_id: int | None
) -> tuple[MappingVideo, bool]:
    """Store a mapping video (never a shopper session); the same bytes again return the row."""
    try:
        get_store_or_error(db, store_id)
        if upload.size == 0:
            raise UploadError("the file is empty", 422)
        container = sniff_container(upload.head)
        if container is None:
            raise UploadError(f"not a supported video: {describe_unknown(upload.head)}", 415)
        existing = db.execute(
            select(MappingVideo).where(
                MappingVideo.store_id == store_id, MappingVideo.sha256 == upload.sha256
            )
        ).scalar_one_or_none()
        if existing is not None:
            discard(upload)
            return existing, False
    except UploadError:
        discard(upload)
        raise
    assert upload.temp_path is not None
    mv = MappingVideo(
        store_id=store_id,
        sha256=upload.sha256,
        size_bytes=upload.size,
        original_name=upload.filename or "mapping-video",
        storage_path="",
        uploaded_by=user_id,
    )
    db.add(mv)
    db.flush()
    folder = mapping_dir(settings, store_id)
    folder.mkdir(parents=True, exist_ok=True)
    final = folder / f"{mv.id}.{EXTENSIONS[container]}"
    os.replace(upload.temp_path, final)
    mv.storage_path = str(final.relative_to(settings.data_dir))
    return mv, True


def save_depth_zip(settings: Settings, mv: MappingVideo, upload: ReceivedUpload) -> int:
    """Unpack a ZIP of 16-bit depth PNGs in millimetres named by video frame (NNNNNN.png)."""
    assert upload.temp_path is not None
    try:
        if upload.head[:2] != b"PK":
            raise UploadError(
                "send the depth frames as a ZIP of 16-bit PNGs named by frame (000000.png ...)",
                415,
            )
        try:
            zf = zipfile.ZipFile(upload.temp_path)
        except zipfile.BadZipFile as exc:
            raise UploadError(f"the depth ZIP cannot be read: {exc}", 422) from exc
        with zf:
            members = []
            for info in zf.infolist():
                if info.is_dir():
                    continue
                m = DEPTH_NAME.match(info.filename)
                if m is None:
                    raise UploadError(
                        f"unexpected file {info.filename!r} in the depth ZIP: want NNNNNN.png", 422
                    )
                members.append((int(m.group(1)), info))
            if not members:
                raise UploadError("the depth ZIP holds no PNG frames", 422)
            if len(members) > MAX_DEPTH_FRAMES:
                raise UploadError(f"more than {MAX_DEPTH_FRAMES} depth frames", 413)
            head = zf.read(members[0][1])
            if head[:8] != b"\x89PNG\r\n\x1a\n" or head[24] != 16:
                raise UploadError(
                    f"{members[0][1].filename} is not a 16-bit PNG (depth in millimetres)", 422
                )
            out = depth_dir(settings, mv)
            tmp = out.with_name(out.name + ".part")
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir(parents=True)
            for idx, info in members:
                with zf.open(info) as src, open(tmp / f"{idx:06d}.png", "wb") as dst:
                    shutil.copyfileobj(src, dst, 1024 * 1024)
            shutil.rmtree(out, ignore_errors=True)
            os.replace(tmp, out)
            return len(members)
    finally:
        discard(upload)


def queue_map(db: Session, *, settings: Settings, mv: MappingVideo, user_id: int | None) -> Job:
    if mv.state in (MappingState.queued.value, MappingState.mapping.value) and mv.job_id:
        job = db.get(Job, mv.job_id)
        if job is not None and job.state in queue.ACTIVE:
            return job
    job = queue.enqueue(
        db,
        kind="map",
        payload={"action": "map", "mapping_video_id": mv.id},
        store_id=mv.store_id,
        created_by=user_id,
        max_attempts=settings.job_max_attempts,
    )
    db.flush()
    mv.state, mv.job_id, mv.error = MappingState.queued.value, job.id, None
    return job


def queue_accept(
    db: Session, *, settings: Settings, store_id: str, user_id: int | None, epochs: int = 30
) -> Job:
    """Queue the accept job, or refuse up front (409, in words) when it could not train a model:
    no mapped video, or placed pieces that label fewer frames than training needs."""
    from backend.stores.service import get_store_spec

    merged = merged_placement(db, settings, store_id)
    if merged is None:
        raise UploadError("no mapped video yet: upload mapping videos and map them first", 409)
    n = tally_labels(merged, get_store_spec(db, store_id)).total()
    if n < MIN_TRAIN_FRAMES:
        raise UploadError(too_few_labels_text(n), 409)
    return queue.enqueue(
        db,
        kind="map",
        payload={"action": "accept", "epochs": int(epochs)},
        store_id=store_id,
        created_by=user_id,
        max_attempts=1,
    )


def too_few_labels_text(n: int) -> str:
    return (
        f"the placed pieces label {n} frames ({LABEL_FPS:g} per second of placed video); training"
        f" needs at least {MIN_TRAIN_FRAMES}: place more pieces (select a waiting one and click"
        " where its first and last keyframes were) or upload more mapping video"
    )


def placement_docs(
    db: Session, settings: Settings, store_id: str
) -> Iterator[tuple[MappingVideo, dict[str, Any]]]:
    """Each mapped video of the store with its placement document (read from its file)."""
    for mv in list_mapping_videos(db, store_id, state=MappingState.mapped.value):
        f = placement_file(settings, mv)
        if f.exists():
            yield mv, json.loads(f.read_text())


def merged_placement(db: Session, settings: Settings, store_id: str) -> dict[str, Any] | None:
    """The placement files of every mapped video of the store as one document (what the accept
    job labels), or None if no video is mapped."""
    docs = [doc for _mv, doc in placement_docs(db, settings, store_id)]
    if not docs:
        return None
    return {
        "version": 1,
        "store_id": store_id,
        "runs": [r for d in docs for r in d["runs"]],
        "pieces": [p for d in docs for p in d["pieces"]],
        "unplaced_spans": [s for d in docs for s in d["unplaced_spans"]],
    }


def list_mapping_videos(db: Session, store_id: str, state: str | None = None) -> list[MappingVideo]:
    q = select(MappingVideo).where(MappingVideo.store_id == store_id)
    if state:
        q = q.where(MappingVideo.state == state)
    return list(db.execute(q.order_by(MappingVideo.uploaded_at)).scalars())


def store_placement(db: Session, settings: Settings, store_id: str) -> dict[str, Any]:
    """Every mapped video's pieces in floor-plan metres, with their scores, for the store page."""
    from backend.stores.service import get_store_spec

    runs: list[dict[str, Any]] = []
    pieces: list[dict[str, Any]] = []
    spans: list[dict[str, Any]] = []
    dropped: list[dict[str, Any]] = []
    spec = get_store_spec(db, store_id)
    tally = LabelTally()
    for mv, doc in placement_docs(db, settings, store_id):
        mine = tally_labels(doc, spec)
        tally.add(mine)
        runs += [
            {
                **r,
                "mapping_video_id": mv.id,
                "video": mv.original_name,
                "labelled_frames": mine.frames[r["run_id"]],
            }
            for r in doc["runs"]
        ]
        spans += doc["unplaced_spans"]
        dropped += untrusted_spans(doc)
        for d in doc["pieces"]:
            pl = d.get("placement") or d.get("candidate")
            path = None
            if pl is not None:
                R, t = pl["R"], pl["t"]
                path = [
                    [R[0][0] * x + R[0][1] * y + t[0], R[1][0] * x + R[1][1] * y + t[1]]
                    for x, y in d["xy"]
                ]
            pieces.append(
                {
                    "id": d["id"],
                    "mapping_video_id": mv.id,
                    "status": d["status"],
                    "span_s": d["span_s"],
                    "frames": d["frames"],
                    "keyframes": len(d["frames"]),
                    "checks": d["checks"],
                    "placement": d.get("placement"),
                    "candidate": d.get("candidate"),
                    "path": path,
                }
            )
    return {
        "store_id": store_id,
        "runs": runs,
        "pieces": pieces,
        "unplaced_spans": spans,
        # placed stretches the labels leave out (backend.domain.labels.trusted_keyframes)
        "unlabelled_spans": dropped,
        # what an accept now would label, and what training needs (the accept is refused below it)
        "labelled_frames": tally.total(),
        "label_fps": LABEL_FPS,
        "min_train_frames": MIN_TRAIN_FRAMES,
        # zones no labelled frame lies in yet: the model would never learn them
        "zones_missing": tally.zones_missing(spec) if runs else [],
        "accept_job": latest_accept_job(db, store_id),
    }


def latest_accept_job(db: Session, store_id: str) -> Job | None:
    """The store's most recent accept (labels + training) job, so a reloaded page follows it."""
    q = (
        select(Job)
        .where(Job.kind == "map", Job.store_id == store_id)
        .order_by(Job.id.desc())
        .limit(200)
    )
    return next((j for j in db.execute(q).scalars() if j.payload.get("action") == "accept"), None)


@contextlib.contextmanager
def placement_lock(f: Path) -> Iterator[None]:
    """One writer at a time for a placement file (an advisory lock on ``<file>.lock``, across
    threads and processes). A click reads the file, changes it and writes it back; the API serves
    clicks on a thread pool (and may run as several processes), so without it the later of two
    clicks at once wrote its copy over the earlier one's and that click was lost."""
    f.parent.mkdir(parents=True, exist_ok=True)
    with open(f.with_suffix(".lock"), "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def write_placement(f: Path, doc: dict[str, Any]) -> None:
    """Replace a placement file at once: readers see the old file or the new one, never a part.
    json.dumps, not json.dump: dump streams through the pure-Python encoder, and a placement file
    of 59 pieces with their scans took 1.0 s of the 1.3 s a click waited (`egocart bench
    clicks`); dumps encodes in C."""
    fd, tmp = tempfile.mkstemp(dir=f.parent, prefix=f.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as out:
            out.write(json.dumps(doc))
        os.replace(tmp, f)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _update_piece(
    db: Session,
    settings: Settings,
    store_id: str,
    piece_id: str,
    change: Callable[[dict[str, Any], StoreSpec], dict[str, Any]],
) -> dict[str, Any]:
    """Apply ``change(doc, spec)`` to the placement file holding the piece; returns the piece.
    The file is read, changed and written under ``placement_lock``."""
    from backend.stores.service import get_store_spec

    spec: StoreSpec | None = None
    for mv in list_mapping_videos(db, store_id, state=MappingState.mapped.value):
        f = placement_file(settings, mv)
        if not f.exists():
            continue
        with placement_lock(f):
            text = f.read_text()
            if json.dumps(piece_id) not in text:
                continue  # not this video's piece: skip parsing it (0.26 s a tour's file)
            doc = json.loads(text)
            if not any(d["id"] == piece_id for d in doc["pieces"]):
                continue
            spec = spec or get_store_spec(db, store_id)
            try:
                d = change(doc, spec)
            except (ValueError, IndexError) as exc:
                raise UploadError(str(exc), 422) from exc
            write_placement(f, doc)
            return dict(d)
    raise UploadError(f"no piece {piece_id!r} in store {store_id!r}", 404)


@lru_cache(maxsize=4)
def _grids_of(spec_json: str) -> PlanGrids:
    return PlanGrids.for_spec(StoreSpec.model_validate_json(spec_json))


def plan_grids(spec: StoreSpec) -> PlanGrids:
    """The plan's rasters the worker scores pieces on (built once per plan: about a second)."""
    return _grids_of(spec.model_dump_json())


def after_admin(doc: dict[str, Any], piece_id: str, spec: StoreSpec) -> dict[str, Any]:
    """Score the admin's placement of a piece on the plan (cost, depth against shelves) and
    search again, chained from it, the later pieces of its run (``rechain_after``)."""
    g = plan_grids(spec)
    d = next(d for d in doc["pieces"] if d["id"] == piece_id)
    settle_points(d, g, spec=spec)
    return {**d, "rechained": rechain_after(doc, piece_id, g)}


def set_piece_points(
    db: Session, settings: Settings, store_id: str, piece_id: str, pairs: list[list[float]]
) -> dict[str, Any]:
    """Place a piece from the admin's (keyframe frame, x, y) points; returns the piece, with the
    ids of the later pieces of its run that were placed anew, chained from it (``rechained``)."""
    points = [(int(p[0]), float(p[1]), float(p[2])) for p in pairs]

    def change(doc: dict[str, Any], spec: StoreSpec) -> dict[str, Any]:
        d = set_points(doc, piece_id, points, spec)
        if misfit(d):  # nothing moved: nothing to score or chain again
            return {**d, "rechained": [], "message": misfit_text(d)}
        return after_admin(doc, piece_id, spec)

    return _update_piece(db, settings, store_id, piece_id, change)


def nudge_piece(
    db: Session, settings: Settings, store_id: str, piece_id: str, nudge: Nudge
) -> dict[str, Any]:
    """Drag / turn / mirror a piece on the plan (about its path centroid); returns the piece,
    scored again on the plan, with the later pieces chained from it as after points."""

    def change(doc: dict[str, Any], spec: StoreSpec) -> dict[str, Any]:
        domain_nudge_piece(doc, piece_id, nudge, spec)
        return after_admin(doc, piece_id, spec)

    return _update_piece(db, settings, store_id, piece_id, change)
