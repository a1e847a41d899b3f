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
