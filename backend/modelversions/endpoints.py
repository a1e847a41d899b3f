"""A store's model versions: listed with their validation figures, switched by an admin."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Any

from fastapi import APIRouter, HTTPException
from pydantic import BaseModel
from sqlalchemy import select

from backend.api.deps import DbSession
from backend.domain.quality import model_trust
from backend.modelversions.models import ModelVersion
from backend.modelversions.service import activate_model_version, list_model_versions
from backend.stores.models import Store

router = APIRouter(prefix="/api/stores/{store_id}", tags=["models"])


class ValidationFigures(BaseModel):
    """Errors on the held-out blocks of the training labels (`worker.localize.metrics.summarize`)."""

    pos_mean_m: float | None = None
    pos_median_m: float | None = None
    ori_mean_deg: float | None = None
    ori_median_deg: float | None = None
    zone_acc_pct: float | None = None


class ModelVersionOut(BaseModel):
    version: str
    created_at: datetime
    active: bool
    train_frames: int | None
    val_frames: int | None
    # per predictor the training recorded ("posenet": the regression heads, "knn": retrieval)
    validation: dict[str, ValidationFigures]
    labels_source: str | None  # "sfm": labelled from the store's mapping videos
    train_seconds: float | None
    # backend.domain.quality.model_trust: a provisional model's sessions end "needs review"
    trusted: bool
    trust_reason: str | None
    trust_detail: str | None  # the reason without "the store's model is provisional: "
    held_out_zone_acc_pct: float | None  # the figures it is judged on
    held_out_pos_median_m: float | None


def _out(mv: ModelVersion) -> ModelVersionOut:
    m: dict[str, Any] = mv.metrics or {}
    val = m.get("val") if isinstance(m.get("val"), dict) else {}
    labels = m.get("labels") if isinstance(m.get("labels"), dict) else {}
    trust = model_trust(m)

    def num(v: Any) -> Any:
        return v if isinstance(v, int | float) and not isinstance(v, bool) else None

    return ModelVersionOut(
        version=mv.version,
        created_at=mv.created_at,
        active=mv.active,
        train_frames=num(m.get("train_frames")),
        val_frames=num(m.get("val_frames")),
        validation={
            k: ValidationFigures.model_validate(
                {f: num(x) for f, x in v.items() if f in ValidationFigures.model_fields}
            )
            for k, v in (val or {}).items()
            if isinstance(v, dict)
        },
        labels_source=str(labels["source"]) if labels and "source" in labels else None,
        train_seconds=num(m.get("train_seconds")),
        trusted=bool(trust["trusted"]),
        trust_reason=trust["reason"],
        trust_detail=trust["detail"],
        held_out_zone_acc_pct=None if trust["zone_acc"] is None else 100.0 * trust["zone_acc"],
        held_out_pos_median_m=num(trust["pos_median_m"]),
    )


def _store_or_404(db: DbSession, store_id: str) -> None:
    if db.get(Store, store_id) is None:
        raise HTTPException(404, f"no store {store_id!r}")


@router.get("/models", response_model=list[ModelVersionOut])
def list_models(store_id: str, db: DbSession) -> list[ModelVersionOut]:
    """The store's localization model versions, newest first, with validation figures."""
    _store_or_404(db, store_id)
    return [_out(mv) for mv in list_model_versions(db, store_id=store_id)]


@router.post("/models/{version}/activate", response_model=ModelVersionOut)
def activate_model(store_id: str, version: str, db: DbSession) -> ModelVersionOut:
    """Make this version the store's only active model; the next localization job uses it."""
    _store_or_404(db, store_id)
    mv = db.execute(
        select(ModelVersion).where(
            ModelVersion.store_id == store_id, ModelVersion.version == version
        )
    ).scalar_one_or_none()
    if mv is None:
        raise HTTPException(404, f"no model version {version!r} for store {store_id!r}")
    if not Path(mv.path).is_dir():
        raise HTTPException(409, f"model version {version!r} has no files any more ({mv.path})")
    activate_model_version(db, model_version=mv)
    return _out(mv)
