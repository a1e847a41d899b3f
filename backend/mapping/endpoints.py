"""Mapping-video routes (admins): upload video and depth, map, see pieces, give points, accept."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from fastapi import APIRouter, HTTPException, Query, Request, Response
from pydantic import BaseModel, ConfigDict, Field

from backend.api.deps import DbSession, SettingsDep
from backend.domain.placement import Nudge
from backend.jobs.schemas import JobOut
from backend.mapping import service
from backend.mapping.models import MappingVideo
from backend.videos.upload import UploadError, receive_multipart

router = APIRouter(prefix="/api/stores/{store_id}", tags=["mapping"])

FILE_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {"file": {"type": "string", "format": "binary"}},
                }
            }
        },
    }
}


class MappingVideoOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: str
    store_id: str
    original_name: str
    size_bytes: int
    depth_frames: int
    state: str
    error: str | None
    job_id: int | None
    summary: dict[str, Any] | None
    uploaded_at: datetime


class PointsIn(BaseModel):
    pairs: list[list[float]] = Field(
        min_length=2, max_length=20, description="[video frame of a keyframe, x m, y m] each"
    )


class TransformIn(BaseModel):
    """A drag / turn / mirror of a piece on the plan, about its path centroid: mirror first
    (left-right), then turn, then shift."""

    dx: float = Field(0.0, ge=-100, le=100, description="shift right, metres")
    dy: float = Field(0.0, ge=-100, le=100, description="shift up (plan y), metres")
    rotate_deg: float = Field(
        0.0, ge=-360, le=360, description="turn counter-clockwise on the plan, degrees"
    )
    mirror: bool = Field(False, description="flip left-right about the centroid")


async def _receive(request: Request, settings: SettingsDep):  # type: ignore[no-untyped-def]
    try:
        return await receive_multipart(
            request.headers.get("content-type", ""),
            request.stream(),
            tmp_dir=settings.uploads_tmp_dir,
            max_bytes=settings.upload_max_bytes,
        )
    except UploadError as exc:
        raise HTTPException(exc.status, str(exc)) from exc


@router.post(
    "/mapping-videos", response_model=MappingVideoOut, status_code=201, openapi_extra=FILE_BODY
)
async def upload_mapping_video(
    store_id: str, request: Request, response: Response, db: DbSession, settings: SettingsDep
) -> MappingVideo:
    """Upload a mapping video of the store (never counted as a shopper session)."""
    upload = await _receive(request, settings)
    try:
        mv, created = service.accept_mapping_upload(
            db,
            settings=settings,
            upload=upload,
            store_id=store_id,
            user_id=getattr(request.state, "user_id", None),
        )
    except UploadError as exc:
        raise HTTPException(exc.status, str(exc)) from exc
    if not created:
        response.status_code = 200
    return mv


@router.get("/mapping-videos", response_model=list[MappingVideoOut])
def list_mapping_videos(store_id: str, db: DbSession) -> list[MappingVideo]:
    """The store's mapping videos with their state."""
    return service.list_mapping_videos(db, store_id)


@router.post(
    "/mapping-videos/{video_id}/depth", response_model=MappingVideoOut, openapi_extra=FILE_BODY
)
async def upload_depth(
    store_id: str, video_id: str, request: Request, db: DbSession, settings: SettingsDep
) -> MappingVideo:
    """The video's depth stream: a ZIP of 16-bit PNGs in millimetres, one per video frame."""
    try:
        mv = service.get_mapping_video(db, store_id, video_id)
    except UploadError as exc:
        raise HTTPException(exc.status, str(exc)) from exc
    upload = await _receive(request, settings)
    try:
        mv.depth_frames = service.save_depth_zip(settings, mv, upload)
    except UploadError as exc:
        raise HTTPException(exc.status, str(exc)) from exc
    return mv


@router.post("/mapping-videos/{video_id}/map", response_model=JobOut, status_code=202)
def map_video(
    store_id: str, video_id: str, request: Request, db: DbSession, settings: SettingsDep
) -> Any:
    """Queue the `map` job: keyframes, SfM per segment, checks, placement on the floor plan."""
    try:
        mv = service.get_mapping_video(db, store_id, video_id)
    except UploadError as exc:
        raise HTTPException(exc.status, str(exc)) from exc
    return service.queue_map(
        db, settings=settings, mv=mv, user_id=getattr(request.state, "user_id", None)
    )


@router.get("/mapping")
def get_mapping(store_id: str, db: DbSession, settings: SettingsDep) -> dict[str, Any]:
    """Every mapped piece's path on the floor plan (metres), its status and scores; how many
    frames an accept would label now (``labelled_frames``; refused under ``min_train_frames``)
    and the store's latest accept job."""
    if db.get(service.Store, store_id) is None:
        raise HTTPException(404, f"no store {store_id!r}")
    out = service.store_placement(db, settings, store_id)
    job = out["accept_job"]
    out["accept_job"] = None if job is None else JobOut.model_validate(job).model_dump(mode="json")
    return out


@router.post("/mapping/pieces/{piece_id}/points")
def set_points(
    store_id: str, piece_id: str, body: PointsIn, db: DbSession, settings: SettingsDep
) -> dict[str, Any]:
    """Place a piece from two or more keyframe -> floor-plan point pairs; returns its residual."""
    if any(len(p) != 3 for p in body.pairs):
        raise HTTPException(422, "each pair is [frame, x, y]")
    try:
        return service.set_piece_points(db, settings, store_id, piece_id, body.pairs)
    except UploadError as exc:
        raise HTTPException(exc.status, str(exc)) from exc


@router.post("/mapping/pieces/{piece_id}/transform")
def transform_piece(
    store_id: str, piece_id: str, body: TransformIn, db: DbSession, settings: SettingsDep
) -> dict[str, Any]:
    """Drag, turn or mirror a piece on the plan; returns it with its share off free space (and
    its residual to the admin's points, if it was placed by points) recomputed."""
    nudge = Nudge(dx=body.dx, dy=body.dy, rotate_deg=body.rotate_deg, mirror=body.mirror)
    try:
        return service.nudge_piece(db, settings, store_id, piece_id, nudge)
    except UploadError as exc:
        raise HTTPException(exc.status, str(exc)) from exc


@router.post("/mapping/accept", response_model=JobOut, status_code=202)
def accept_mapping(
    store_id: str,
    request: Request,
    db: DbSession,
    settings: SettingsDep,
    epochs: int = Query(30, ge=1, le=200, description="Training epochs (fewer: a quick check)."),
) -> Any:
    """Write labels from the placed pieces and train (then activate) a model: a job."""
    if db.get(service.Store, store_id) is None:
        raise HTTPException(404, f"no store {store_id!r}")
    try:
        return service.queue_accept(
            db,
            settings=settings,
            store_id=store_id,
            user_id=getattr(request.state, "user_id", None),
            epochs=epochs,
        )
    except UploadError as exc:
        raise HTTPException(exc.status, str(exc)) from exc
