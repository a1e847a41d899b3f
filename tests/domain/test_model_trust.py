"""Which models vouch for their sessions: the rule in backend.domain.quality.model_trust."""

from __future__ import annotations

from backend.domain.quality import model_trust


def _held_out(zone_acc: float, pos_median_m: float) -> dict[str, object]:
    return {"held_out": {"frames": 400, "zone_acc": zone_acc, "pos_median_m": pos_median_m}}


def test_the_smoothed_held_out_blocks_decide_by_zone_and_by_place() -> None:
    # the two demo-store models the limits were chosen between (docs/trust.md)
    assert model_trust(_held_out(0.919, 0.20))["trusted"]
    two_tours = model_trust(_held_out(0.63, 1.84))
    assert not two_tours["trusted"]
    assert "63 % of frames" in two_tours["reason"] and "1.8 m off" in two_tours["reason"]
    # either shortfall alone is enough
    wrong_zone = model_trust(_held_out(0.75, 0.3))
    assert not wrong_zone["trusted"] and "m off" not in wrong_zone["reason"]
    far = model_trust(_held_out(0.95, 1.2))
    assert not far["trusted"] and "right zone" not in far["reason"]
    assert far["reason"] == f"the store's model is provisional: {far['detail']}"


def test_a_model_trained_before_the_held_out_figures_is_judged_on_its_position_alone() -> None:
    def legacy(knn_median: float) -> dict[str, object]:
        heads = {
            "posenet": {"pos_median_m": 2.1, "zone_acc_pct": 60.0},
            "knn": {"pos_median_m": knn_median, "zone_acc_pct": 60.0},
        }
        return {"val": heads, "val_frames": 775}

    ok = model_trust(legacy(0.26))
    assert ok["trusted"] and ok["judged_on"] == "val" and ok["zone_acc"] is None
    assert not model_trust(legacy(2.4))["trusted"]
    # nothing recorded at all (a hand-registered model): nothing to judge it by
    assert model_trust({})["trusted"] and model_trust({})["judged_on"] is None
