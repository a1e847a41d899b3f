"""A video that is not of the store never becomes a confident session.

A broadcast test clip (colour bars, made here with OpenCV) and a cart video rendered in another
store layout both end "needs review" with the sentence a person reads; the store's own demo
session stays ready with almost every frame localized; a covered lens for a stretch inside a
session is written unlocalized, not as a zone. Uses the tiny demo store's cached model.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import pyarrow as pa
import pytest

from backend.domain.quality import quality, review_reason, unlocalized_mask
from backend.stores.spec import StoreSpec
from tests.browser.stack import demo_model_dir, demo_store_dir

if TYPE_CHECKING:
    from worker.localize.localizer import Localizer
    from worker.localize.smoother import Observations, SmoothedTrack

pytestmark = pytest.mark.slow
pytest.importorskip("worker.sim.render", reason="the demo-store generator is not in this tree")


@pytest.fixture(scope="module")
def tiny() -> tuple[Path, Path]:
    store = demo_store_dir()
    model = demo_model_dir(store)
    assert model is not None, "the tiny store's model failed to train"
    return store, model


def _write(path: Path, frames: list[np.ndarray], fps: float = 3.0) -> Path:
    h, w = frames[0].shape[:2]
    out = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, (w, h))
    assert out.isOpened()
    for f in frames:
        out.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    out.release()
    return path


def _localize(video: Path, model: Path) -> pa.Table:
    from worker.localize.pipeline import localize_video

    store = StoreSpec.load(model / "store.json")
    return localize_video(
        video, store=store, model_dir=model, sample_fps=3.0, progress=lambda p, s: None
    )


def _verdict(table: pa.Table) -> tuple[dict[str, object], str | None]:
    q = quality(
        table.column("zone_id").to_numpy(),
        table.column("position_sigma_m").to_numpy(),
        table.column("zone_confidence").to_numpy(),
    )
    return q, review_reason(q)


def _session_video(store: Path) -> Path:
    sess = sorted(p for p in (store / "sessions").iterdir() if p.is_dir())[0]
    return next(sess / n for n in ("video.mp4", "video.webm") if (sess / n).exists())


def _smooth_with_heads_median(
    loc: Localizer, obs: Observations, q50: float, path_min: float | None
) -> SmoothedTrack:
    """Smooth `obs` as a whole video with the heads test on (the tiny model records too few
    held-out frames for it): the recorded median set to `q50`, the path floor to `path_min`."""
    saved = loc.art.ood
    stats = {**saved.stats, "frames": 5000, "disagree_q50": q50}
    loc.art.ood = replace(saved, path_min=path_min, stats=stats)
    try:
        return loc.smooth(obs, 1 / 3)
    finally:
        loc.art.ood = saved


def test_colour_bars_and_another_layout_end_needing_review(
    tiny: tuple[Path, Path], tmp_path: Path
) -> None:
    from worker.localize.foreign import colour_bars, plain_store_frames

    _, model = tiny
    # Another layout here is the plain three-shelf plan: the tiny store maps one corner with
    # one validation block, too few for the whole-video path test, so only the frames' own
    # similarity judges it. The generator's look-alike layouts are the bench's foreign rows,
    # judged by a whole-store model (test_a_video_that_does_not_follow_a_path... below covers
    # the path test itself).
    for name, frames in (
        ("colour bars", colour_bars(45, 320, 240)),  # 15 s test clip
        ("another layout", plain_store_frames(45, 320, 240)),
    ):
        table = _localize(_write(tmp_path / "clip.mp4", frames), model)
        q, reason = _verdict(table)
        assert reason is not None, (name, q)
        assert "of frames do not look like this store: is it the right store?" in reason
        # the frames it does write have no zone and say their position is unknown
        un = unlocalized_mask(
            table.column("zone_id").to_numpy(), table.column("position_sigma_m").to_numpy()
        )
        assert (table.column("zone_confidence").to_numpy()[un] == 0).all()
        if name == "colour bars":
            assert un.all(), q


def test_the_stores_own_session_is_ready_and_a_covered_lens_is_unlocalized(
    tiny: tuple[Path, Path],
) -> None:
    from worker.localize.foreign import covered_lens
    from worker.localize.pipeline import get_localizer
    from worker.localize.video import decode_sampled

    store, model = tiny
    video = _session_video(store)
    q, reason = _verdict(_localize(video, model))
    assert reason is None, q
    assert q["unlocalized_frames"] / q["frames"] < 0.01, q

    loc = get_localizer(model)
    frames = list(decode_sampled(video, 3.0, loc.art.input_hw).frames[:90])  # the first 30 s
    a, b = 30, 60  # a hand over the lens for 10 s
    frames[a:b] = covered_lens(frames[a:b])
    _, obs, _ = loc.observations(loc.features(frames))
    track = loc.smooth(obs, 1 / 3)
    un = unlocalized_mask(track.zone_id, track.position_sigma_m)
    assert un[a + 3 : b - 3].all(), "the covered stretch is written unlocalized"
    outside = np.r_[un[: a - 3], un[b + 3 :]]
    assert outside.mean() < 0.01
    assert (track.zone_id[~un] >= 0).all()


def test_a_video_that_does_not_follow_a_path_through_the_store_is_unlocalized_as_a_whole(
    tiny: tuple[Path, Path],
) -> None:
    """Frames that each look like the store but jump around its plan (the store's own session
    with its frames shuffled in time: what another store built from the same shelf modules looks
    like to the localizer) fail the whole-video path test; the session in order passes it."""
    from worker.localize.pipeline import get_localizer
    from worker.localize.video import decode_sampled

    store, model = tiny
    loc = get_localizer(model)
    frames = list(decode_sampled(_session_video(store), 3.0, loc.art.input_hw).frames[:150])
    feats = loc.features(frames)
    shuffled = feats[np.random.default_rng(0).permutation(len(feats))]

    def judged(f: np.ndarray, floor: float | None) -> tuple[float, np.ndarray]:
        saved = loc.art.ood
        loc.art.ood = replace(saved, path_min=floor)
        try:
            _, obs, _ = loc.observations(f)
            track = loc.smooth(obs, 1 / 3)
        finally:
            loc.art.ood = saved
        assert track.path_consistency is not None
        return track.path_consistency, unlocalized_mask(track.zone_id, track.position_sigma_m)

    in_order, _ = judged(feats, None)
    jumping, _ = judged(shuffled, None)
    assert jumping < 0.5 * in_order, (jumping, in_order)
    floor = (in_order + jumping) / 2
    _, un = judged(shuffled, floor)
    assert un.all()
    _, un = judged(feats, floor)
    assert un.mean() < 0.01


def test_a_video_whose_heads_disagree_more_than_the_stores_own_frames_is_unlocalized(
    tiny: tuple[Path, Path],
) -> None:
    """The whole-video heads test: the store's own session passes a ceiling above its median
    heads' disagreement and is unlocalized as a whole under one below it (the tiny model has
    too few held-out frames for the test, so the recorded median is set here)."""
    from worker.localize.evidence import HEADS_FACTOR
    from worker.localize.pipeline import get_localizer
    from worker.localize.video import decode_sampled

    store, model = tiny
    loc = get_localizer(model)
    assert loc.art.ood.heads_max() is None, "the tiny model should have the test off"
    frames = list(decode_sampled(_session_video(store), 3.0, loc.art.input_hw).frames[:150])
    _, obs, _ = loc.observations(loc.features(frames))

    def judged(q50: float) -> tuple[float, np.ndarray]:
        track = _smooth_with_heads_median(loc, obs, q50, None)
        assert track.heads_disagreement is not None
        return track.heads_disagreement, unlocalized_mask(track.zone_id, track.position_sigma_m)

    median, un = judged(1e6)
    assert median > 0 and un.mean() < 0.01
    _, un = judged(2.0 * median / HEADS_FACTOR)
    assert un.mean() < 0.01
    _, un = judged(0.5 * median / HEADS_FACTOR)
    assert un.all()


def test_what_a_mostly_foreign_video_leaves_localized_is_judged_by_the_heads_test_too(
    tiny: tuple[Path, Path],
) -> None:
    """A video of which only a handful of frames pass the frame test (here the store's own
    session with the lens covered for all but 18 of its 90 frames) leaves too few frames for a
    whole-video test; those few are still judged by the heads test: refused under a ceiling
    below their median disagreement, kept under one above it. A short video (under 30 frames)
    is not judged as a whole at all."""
    from worker.localize.evidence import CONSISTENCY_MIN_FRAMES, HEADS_FACTOR, REMAINDER_MIN_FRAMES
    from worker.localize.foreign import covered_lens
    from worker.localize.pipeline import get_localizer
    from worker.localize.video import decode_sampled

    store, model = tiny
    loc = get_localizer(model)
    frames = list(decode_sampled(_session_video(store), 3.0, loc.art.input_hw).frames[:90])
    keep = 18
    assert REMAINDER_MIN_FRAMES <= keep < CONSISTENCY_MIN_FRAMES
    frames[keep:] = covered_lens(frames[keep:])
    feats = loc.features(frames)
    whole = loc.observations(feats)[1]
    start = loc.observations(feats[:keep])[1]

    def judged(obs: Observations, q50: float) -> tuple[float | None, np.ndarray]:
        track = _smooth_with_heads_median(loc, obs, q50, 0.0)
        assert track.path_consistency is None, "the path test needs 30 localized frames"
        return track.heads_disagreement, unlocalized_mask(track.zone_id, track.position_sigma_m)

    median, un = judged(whole, 1e6)
    assert median is not None and median > 0
    # the tiny model flags the session's first frame on its own (one frame: no stretch)
    assert un[: keep - 3].sum() <= 1 and un[keep + 3 :].all(), "the covered part alone is cut"
    _, un = judged(whole, 2.0 * median / HEADS_FACTOR)
    assert un[: keep - 3].sum() <= 1
    _, un = judged(whole, 0.5 * median / HEADS_FACTOR)
    assert un.all(), "the remainder of a mostly covered video is refused by the heads test"
    short, un = judged(start, 0.5 * median / HEADS_FACTOR)
    assert short is None and un.sum() <= 1, "a short video is judged by its frames only"


def test_a_model_trained_before_the_evidence_was_recorded_still_loads(
    tiny: tuple[Path, Path], tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from worker.localize.artifact import load_artifact
    from worker.localize.foreign import colour_bars
    from worker.localize.localizer import Localizer

    _, model = tiny
    old = tmp_path / "old-model"
    shutil.copytree(model, old)
    cfg = json.loads((old / "config.json").read_text())
    cfg.pop("ood")
    cfg.pop("calibration", None)
    (old / "config.json").write_text(json.dumps(cfg))
    art = load_artifact(old)
    with caplog.at_level("WARNING", logger="egocart.localize"):
        ood = art.ood
    assert ood.source == "index fallback" and "retrain to record them" in caplog.text
    loc = Localizer(art)
    _, obs, _ = loc.observations(loc.features(colour_bars(20, 160, 120)))
    assert loc.out_of_store(obs).all()
