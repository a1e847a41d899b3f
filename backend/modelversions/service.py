"""Register, activate and find a store's localization model versions."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from backend.domain.quality import model_trust
from backend.modelversions.models import ModelVersion


def register_model_version(
    db: Session,
    *,
    store_id: str,
    path: str,
    metrics: dict[str, Any],
    version: str | None = None,
    activate: bool = True,
) -> ModelVersion:
    """Add a model version for a store (and make it the only active one if asked)."""
    version = version or datetime.now(UTC).strftime("%Y%m%dT%H%M%S%fZ")
    mv = db.execute(
        select(ModelVersion).where(
            ModelVersion.store_id == store_id, ModelVersion.version == version
        )
    ).scalar_one_or_none()
    if mv is None:
        mv = ModelVersion(store_id=store_id, version=version)
        db.add(mv)
    mv.path, mv.metrics = str(path), metrics
    db.flush()
    if activate:
        activate_model_version(db, model_version=mv)
    return mv


def activate_model_version(db: Session, *, model_version: ModelVersion) -> None:
    """Make this version the store's active one."""
    db.execute(
        update(ModelVersion)
        .where(ModelVersion.store_id == model_version.store_id, ModelVersion.id != model_version.id)
        .values(active=False)
    )
    model_version.active = True
    db.flush()


def get_active_model_version(db: Session, *, store_id: str) -> ModelVersion | None:
    """The store's active model version, or None."""
    return db.execute(
        select(ModelVersion).where(ModelVersion.store_id == store_id, ModelVersion.active.is_(True))
    ).scalar_one_or_none()


def list_model_versions(db: Session, *, store_id: str) -> list[ModelVersion]:
    return list(
        db.execute(
            select(ModelVersion)
            .where(ModelVersion.store_id == store_id)
            .order_by(ModelVersion.created_at.desc(), ModelVersion.id.desc())
        ).scalars()
    )


def activation_by_trust(db: Session, *, store_id: str, metrics: dict[str, Any]) -> tuple[bool, str]:
    """Whether a newly trained model should become active, and the sentence that says why.

    A trusted model (backend.domain.quality.model_trust) always does. A provisional one does
    only where the store has no trusted active model, so that uploads are localized at all;
    its sessions then end "needs review". It never replaces a trusted model."""
    trust = model_trust(metrics)
    if trust["trusted"]:
        return True, "trusted on its held-out stretches; active"
    active = get_active_model_version(db, store_id=store_id)
    if active is not None and model_trust(active.metrics or {})["trusted"]:
        return False, f"{trust['reason']}; the trusted version {active.version} stays active"
    return True, f"{trust['reason']}; active as provisional: its sessions need review"
