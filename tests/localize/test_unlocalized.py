"""Frames that do not look like the store: short gaps bridged, long stretches unlocalized."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from backend.domain.quality import UNLOCALIZED_SIGMA_M, quality, review_reason
from worker.localize.artifact import ModelArtifact
from worker.localize.evidence import OodModel
from worker.localize.localizer import Localizer
from worker.localize.retrieval import RetrievalIndex
from worker.localize.smoother import Observations, SmootherParams


def _localizer(store, xy) -> Localizer:  # type: ignore[no-untyped-def]
    art = ModelArtifact(
        path=Path("."),
        pose=None,  # type: ignore[arg-type]  # smooth() needs no heads
        index=RetrievalIndex(np.zeros((len(xy), 4)), xy, xy, np.zeros(len(xy))),
        store=store,
        config={
            "input_hw": [120, 160],
            "smoother": SmootherParams(sigma_reg_m=0.6, sigma_ret_m=0.6).to_dict(),
            "ood": OodModel(sim_floor=0.6, sim_soft=0.8, disagree_max=None).to_dict(),
        },
        metrics={},
    )
    return Localizer(art, extractor=object())  # type: ignore[arg-type]


def _observations(xy: np.ndarray, uv: np.ndarray, foreign: slice) -> Observations:
    rng = np.random.default_rng(0)
    n, k = len(xy), 3
    reg = xy + rng.normal(0, 0.3, xy.shape)
    cand = reg[:, None, :] + rng.normal(0, 0.3, (n, k, 2))
    sim = np.tile([0.9, 0.89, 0.88], (n, 1))
    # a foreign stretch: best matches are poor, and anywhere in the store
    sim[foreign] = [0.3, 0.29, 0.28]
    cand[foreign] = rng.uniform([0, 0], [20, 14], (len(range(n)[foreign]), k, 2))
    reg[foreign] = rng.uniform([0, 0], [20, 14], (len(range(n)[foreign]), 2))
    return Observations(
        reg_xy=reg,
        reg_uv=uv,
        zone_prob=np.full((n, 4), 0.25),
        cand_xy=cand,
        cand_uv=np.repeat(uv[:, None, :], k, 1),
        cand_sim=sim,
    )


def test_a_long_foreign_stretch_is_unlocalized_and_the_track_resumes(store, track) -> None:
    xy, uv = track
    loc = _localizer(store, xy)
    out = loc.smooth(_observations(xy, uv, slice(40, 64)), 1 / 3)  # 8 s covered
    un = (out.zone_id == -1) & (out.position_sigma_m >= UNLOCALIZED_SIGMA_M)
    assert un[41:63].all() and not un[:38].any() and not un[66:].any()
    assert (out.zone_confidence[un] == 0).all()
    assert np.allclose(out.xy[45], out.xy[39]), "an unlocalized frame holds the last position"
    err = np.linalg.norm(out.xy - xy, axis=1)
    assert err[80:].mean() < 1.0, "the track is found again after the stretch"
    q = quality(out.zone_id, out.position_sigma_m, out.zone_confidence)
    # 24 of 137 frames (18 %): below the review threshold (20 %), the session stays ready
    assert q["unlocalized_frames"] == int(un.sum()) == 24 and review_reason(q) is None


def test_a_short_foreign_gap_is_bridged(store, track) -> None:
    xy, uv = track
    loc = _localizer(store, xy)
    out = loc.smooth(_observations(xy, uv, slice(50, 53)), 1 / 3)  # 1 s
    assert (out.zone_id >= 0).all() and (out.position_sigma_m < UNLOCALIZED_SIGMA_M).all()
    assert np.linalg.norm(out.xy[50:53] - xy[50:53], axis=1).max() < 2.0


def test_a_video_that_is_all_foreign_is_all_unlocalized_and_needs_review(store, track) -> None:
    xy, uv = track
    loc = _localizer(store, xy)
    out = loc.smooth(_observations(xy[:20], uv[:20], slice(0, 20)), 1 / 3)
    assert (out.zone_id == -1).all()
    q = quality(out.zone_id, out.position_sigma_m, out.zone_confidence)
    assert review_reason(q) == (
        "100 % of frames do not look like this store: is it the right store? "
        "(excluded from analytics until an administrator includes it)"
    )
