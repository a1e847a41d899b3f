"""A model trained on too little material is provisional: it never replaces a trusted model,
the sessions it localizes wait for an administrator with the reason, and the store's model
list says which versions are trusted and why not.

The figures are the ones training records (`worker.train.trainer.held_out_summary`): zone
accuracy and median position error of the smoothed held-out blocks of its own runs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from backend.core.settings import Settings
from backend.db.session import session_scope
from backend.modelversions.service import (
    activation_by_trust,
    get_active_model_version,
    register_model_version,
)
from tests.accounts.helpers import STORE_ID, admin_bearer, api, bearer, make_store, make_users
from tests.support.written import wait_status, write_session


def _metrics(zone_acc: float, pos_median_m: float) -> dict[str, Any]:
    return {
        "train_frames": 3000,
        "val_frames": 400,
        "val": {"knn": {"pos_mean_m": 0.5, "pos_median_m": 0.3, "zone_acc_pct": 95.0}},
        "held_out": {
            "blocks": 40,
            "frames": 400,
            "zone_acc": zone_acc,
            "pos_median_m": pos_median_m,
            "pos_mean_m": pos_median_m * 1.5,
            "localized_share": 1.0,
        },
    }


TRUSTED = _metrics(0.96, 0.35)
TWO_TOURS = _metrics(0.65, 3.2)  # what two mapping tours of the demo store gave


def _train(settings: Settings, tmp: Path, version: str, metrics: dict[str, Any]) -> int:
    """Register a trained version as the accept job does; returns its id."""
    (tmp / version).mkdir()
    with session_scope(settings.sqlalchemy_url) as db:
        activate, _ = activation_by_trust(db, store_id=STORE_ID, metrics=metrics)
        mv = register_model_version(
            db,
            store_id=STORE_ID,
            path=str(tmp / version),
            metrics=metrics,
            version=version,
            activate=activate,
        )
        return mv.id


def _active(settings: Settings) -> str | None:
    with session_scope(settings.sqlalchemy_url, writes=False) as db:
        mv = get_active_model_version(db, store_id=STORE_ID)
        return mv.version if mv else None


def test_a_store_whose_only_model_is_provisional_gets_its_sessions_held_for_review(
    settings: Settings, tmp_path: Path
) -> None:
    make_users(settings)
    make_store(settings)
    weak = _train(settings, tmp_path, "two-tours", TWO_TOURS)
    # the store had no model: uploads are localized, but nothing it says counts yet
    assert _active(settings) == "two-tours"
    write_session(settings, "by-weak", STORE_ID, 100, model_version_id=weak)
    with api(settings) as client:
        admin = admin_bearer(client)
        manager = bearer(client, admin, "manager")
        s = wait_status(client, "by-weak", admin)
        assert s["status"] == "needs_review", s
        reason = s["summary"]["review_reason"]
        assert reason.startswith("the store's model is provisional"), reason
        assert "65 % of frames (trusted from 80 %)" in reason
        assert "3.2 m off" in reason
        # every frame was localized: the video is fine, the model is not
        assert s["summary"]["quality"]["localized_share"] == 1.0
        dwell = client.get(
            "/api/analytics/dwell",
            params={"store_id": STORE_ID, "source": "localized"},
            headers=manager,
        ).json()
        assert dwell["sessions"] == 0

        listed = client.get(f"/api/stores/{STORE_ID}/models", headers=manager).json()
        assert [(m["version"], m["active"], m["trusted"]) for m in listed] == [
            ("two-tours", True, False)
        ]
        assert listed[0]["held_out_zone_acc_pct"] == 65.0
        assert listed[0]["held_out_pos_median_m"] == 3.2
        assert listed[0]["trust_reason"].startswith("the store's model is provisional")


def test_a_provisional_model_never_replaces_a_trusted_one(
    settings: Settings, tmp_path: Path
) -> None:
    make_users(settings)
    make_store(settings)
    good = _train(settings, tmp_path, "v1", TRUSTED)
    _train(settings, tmp_path, "v2-weak", TWO_TOURS)
    assert _active(settings) == "v1"
    with session_scope(settings.sqlalchemy_url, writes=False) as db:
        keep, why = activation_by_trust(db, store_id=STORE_ID, metrics=TWO_TOURS)
    assert not keep and why.endswith("the trusted version v1 stays active")
    # a newer trusted model does replace the active one
    _train(settings, tmp_path, "v3", _metrics(0.93, 0.5))
    assert _active(settings) == "v3"

    write_session(settings, "by-trusted", STORE_ID, 100, model_version_id=good)
    with api(settings) as client:
        admin = admin_bearer(client)
        s = wait_status(client, "by-trusted", admin)
        assert s["status"] == "ready", s
        assert s["summary"]["review_reason"] is None
        listed = client.get(f"/api/stores/{STORE_ID}/models", headers=admin).json()
        assert {m["version"]: m["trusted"] for m in listed} == {
            "v1": True,
            "v2-weak": False,
            "v3": True,
        }
