"""Out-of-store evidence: thresholds from the store's own frames, runs to bridge or cut."""

from __future__ import annotations

import numpy as np

from worker.localize.calibration import apply_calibration, fit_isotonic, reliability
from worker.localize.evidence import fit_ood, long_runs, running_median


def test_thresholds_come_from_the_stores_own_frames_and_flag_a_foreign_stretch() -> None:
    rng = np.random.default_rng(0)
    own = np.clip(rng.normal(0.85, 0.04, 600), 0, 1)
    ood = fit_ood(own, rng.gamma(2.0, 0.5, 600), np.arange(600) // 30)
    assert 0.6 < ood.sim_floor < ood.sim_soft < 0.85
    session = np.clip(rng.normal(0.85, 0.04, 120), 0, 1)
    session[40:70] = rng.normal(0.3, 0.02, 30)  # colour bars for 10 s
    flags = ood.flags(session, np.ones(120))
    assert flags[42:68].all() and not flags[:38].any() and not flags[72:].any()
    # one odd frame is not a foreign stretch
    blip = np.full(50, 0.85)
    blip[25] = 0.2
    assert not ood.flags(blip, None).any()
    assert running_median(blip)[25] == 0.85


def test_short_gaps_are_bridged_long_ones_and_the_ends_are_cut() -> None:
    f = np.zeros(30, bool)
    f[5:8] = True  # 3 frames: bridged
    f[12:22] = True  # 10 frames: cut
    f[28:] = True  # at the end: nothing to bridge it with
    cut = long_runs(f, 7)
    assert not cut[5:8].any() and cut[12:22].all() and cut[28:].all()
    assert cut.sum() == 12
    assert long_runs(np.ones(4, bool), 7).all(), "a video that is all foreign is all cut"


def test_isotonic_calibration_fixes_an_overconfident_score() -> None:
    rng = np.random.default_rng(1)
    conf = rng.uniform(0.5, 1.0, 4000)
    correct = rng.uniform(0, 1, 4000) < (conf - 0.3)  # 20 points over-confident
    cal = fit_isotonic(conf[:2000], correct[:2000])
    raw_ece, _ = reliability(conf[2000:], correct[2000:])
    cal_ece, bins = reliability(apply_calibration(cal, conf[2000:]), correct[2000:])
    assert raw_ece > 0.15 and cal_ece < 0.05
    assert sum(b["n"] for b in bins) == 2000
    assert np.all(np.diff(cal["y"]) >= 0)
    assert fit_isotonic(conf[:5], correct[:5])["method"] == "identity"


def test_a_video_less_like_the_store_than_its_own_frames_gets_no_benefit_of_the_doubt() -> None:
    rng = np.random.default_rng(2)
    own = np.clip(rng.normal(0.85, 0.05, 600), 0, 1)
    ood = fit_ood(own, None, np.arange(600) // 30)
    # another store: look-alike shelves, many frames above the hard floor, few typical ones
    other = rng.normal((ood.sim_floor + ood.sim_soft) / 2, 0.01, 90)
    assert (other > ood.sim_floor).mean() > 0.9
    assert ood.flags(other, None).mean() > 0.6
    # the store's own session with a few poor frames keeps them
    session = np.clip(rng.normal(0.85, 0.05, 90), 0, 1)
    session[10:14] = ood.sim_soft - 0.02
    assert not ood.flags(session, None).any()


def test_the_heads_ceiling_comes_from_the_stores_own_held_out_frames() -> None:
    from worker.localize.evidence import HEADS_FACTOR, HEADS_MIN_FRAMES

    rng = np.random.default_rng(3)
    n = 1200
    disagree = rng.gamma(2.0, 1.0, n)  # metres, median about 1.7
    ood = fit_ood(np.clip(rng.normal(0.85, 0.04, n), 0, 1), disagree, np.arange(n) // 30)
    ceiling = ood.heads_max()
    assert ceiling is not None
    assert ceiling == HEADS_FACTOR * ood.stats["disagree_q50"]
    assert 1.0 < ood.stats["disagree_q50"] < 2.5
    # too few recorded frames, or none recorded: no whole-video heads test
    few = fit_ood(np.full(300, 0.85), disagree[:300], np.arange(300) // 30)
    assert few.stats["frames"] < HEADS_MIN_FRAMES and few.heads_max() is None
    assert fit_ood(np.full(n, 0.85), None, np.arange(n) // 30).heads_max() is None


def test_a_stored_path_floor_follows_todays_factor() -> None:
    from worker.localize.evidence import PATH_FACTOR, OodModel

    d = {
        "sim_floor": 0.6,
        "sim_soft": 0.7,
        "disagree_max": 20.0,
        "path_min": 0.8 * 0.4,  # written by a model trained with the former factor
        "stats": {"path_consistency_q10_50_90": [0.3, 0.4, 0.45]},
    }
    assert OodModel.from_dict(d).path_min == PATH_FACTOR * 0.4
    assert OodModel.from_dict({**d, "path_min": None}).path_min is None, "the test stays off"
