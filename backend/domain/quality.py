"""How much of a localized session can be trusted: unlocalized frames and a quality score.

A frame the localizer could not place (it does not look like the store: covered lens, another
store, a test pattern) is written with zone_id -1, zone_confidence 0 and position_sigma_m
UNLOCALIZED_SIGMA_M: no zone, and a position that says "anywhere in the store". Its x, y are the
last localized position held (finite, so time-based analytics stay well defined), never a guess
presented as a place.
"""

from __future__ import annotations

from typing import Any

import numpy as np

UNLOCALIZED_SIGMA_M = 100.0
# A session with a larger share of unlocalized frames is not "ready": it needs review.
REVIEW_SHARE = 0.2


def unlocalized_mask(zone_id: Any, sigma: Any) -> np.ndarray:
    z = np.asarray(zone_id)
    s = np.asarray(sigma, np.float64)
    return np.asarray((z < 0) & ~(s < UNLOCALIZED_SIGMA_M), bool)  # NaN sigma counts too


def quality(zone_id: Any, sigma: Any, confidence: Any | None = None) -> dict[str, Any]:
    """Share of localized frames, mean position sigma and mean zone confidence of those."""
    un = unlocalized_mask(zone_id, sigma)
    n = len(un)
    loc = ~un
    s = np.asarray(sigma, np.float64)[loc]
    out: dict[str, Any] = {
        "frames": int(n),
        "unlocalized_frames": int(un.sum()),
        "localized_share": float(loc.mean()) if n else 0.0,
        "mean_sigma_m": float(np.nanmean(s)) if loc.any() and np.isfinite(s).any() else None,
        "mean_zone_confidence": None,
    }
    if confidence is not None and loc.any():
        c = np.asarray(confidence, np.float64)[loc]
        out["mean_zone_confidence"] = float(np.nanmean(c)) if np.isfinite(c).any() else None
    # One number for the list: the localized share, discounted by position uncertainty
    # (1 at <= 0.5 m, 0.5 at 2 m, never below 0.25 for a localized frame).
    sig = out["mean_sigma_m"]
    disc = 1.0 if sig is None else float(np.clip(1.0 / (1.0 + max(0.0, sig - 0.5) / 1.5), 0.25, 1))
    out["score"] = round(100.0 * out["localized_share"] * disc, 1)
    return out


def review_reason(q: dict[str, Any], threshold: float = REVIEW_SHARE) -> str | None:
    """The sentence a session that needs review shows, or None when it can be trusted."""
    n = q["frames"]
    if n == 0:
        return "the session has no frames: is it the right video?"
    share = q["unlocalized_frames"] / n
    if share <= threshold:
        return None
    return (
        f"{100 * share:.0f} % of frames do not look like this store: is it the right store? "
        "(excluded from analytics until an administrator includes it)"
    )


# A model is trusted when, on stretches of its own runs it never trained on (the held-out
# blocks, smoothed as 10 s runs), it finds the right zone and place often enough. Chosen on
# validation data only, the held-out blocks of two demo-store models: all 10 training runs gave
# 91.9 % and 0.20 m (median), two tours 63 % and 1.84 m; the limits lie between, leaving the
# well-trained model room to vary (docs/trust.md, "A model trained on too little material").
MODEL_MIN_ZONE_ACC = 0.8
MODEL_MAX_POS_MEDIAN_M = 1.0


def model_trust(metrics: dict[str, Any]) -> dict[str, Any]:
    """Whether a model's held-out figures vouch for the sessions it localizes.

    Judged on the smoothed held-out blocks (``metrics["held_out"]``, see
    worker.train.trainer.held_out_summary); a model trained before those were recorded is
    judged on its per-frame validation figures (``metrics["val"]``): the median position error of
    the better of its two heads only.
    Returns {"trusted", "reason", "detail" (the reason without its opening), "zone_acc",
    "pos_median_m", "frames", "judged_on"}; a model with no figures at all is not judged."""
    h = metrics.get("held_out") or {}
    heads = [v for v in (metrics.get("val") or {}).values() if isinstance(v, dict)]
    acc = pos = n = on = None
    if h.get("zone_acc") is not None:
        acc, pos, n, on = h["zone_acc"], h.get("pos_median_m"), h.get("frames"), "held_out"
    elif heads:
        # per-frame zone figures run lower than smoothed ones: only the position is judged
        pos = min(v["pos_median_m"] for v in heads)
        n, on = metrics.get("val_frames"), "val"
    weak = []
    if acc is not None and acc < MODEL_MIN_ZONE_ACC:
        weak.append(
            f"finds the right zone for {100 * acc:.0f} % of frames "
            f"(trusted from {100 * MODEL_MIN_ZONE_ACC:.0f} %)"
        )
    if pos is not None and pos > MODEL_MAX_POS_MEDIAN_M:
        weak.append(
            f"places them {pos:.1f} m off (median; trusted up to {MODEL_MAX_POS_MEDIAN_M:.1f} m)"
        )
    detail = reason = None
    if weak:
        detail = (
            f"on stretches of its mapping videos it did not train on, it {' and '.join(weak)}. "
            "Record more mapping videos (every aisle both ways, and trips like a shopper's) "
            "and accept the placement again"
        )
        reason = f"the store's model is provisional: {detail}"
    return {
        "trusted": not weak,
        "reason": reason,
        "detail": detail,
        "zone_acc": acc,
        "pos_median_m": pos,
        "frames": n,
        "judged_on": on,
    }


def session_review_reason(q: dict[str, Any], model_metrics: dict[str, Any] | None) -> str | None:
    """Why a localized session is not ready: its frames do not look like the store, or the model
    that localized it is provisional (``model_trust``); None when it can be trusted."""
    reason = review_reason(q)
    if reason is None and model_metrics is not None:
        trust = model_trust(model_metrics)
        if not trust["trusted"]:
            reason = (
                f"{trust['reason']} (excluded from analytics until an administrator includes it)"
            )
    return reason
