"""The worker's localize job: a clear failure without a model or with a broken video."""

from __future__ import annotations

from pathlib import Path

import pytest

from worker.localize.errors import LocalizationError
from worker.localize.pipeline import localize_video


def test_store_without_a_model_fails_clearly(tmp_path: Path, store) -> None:
    video = tmp_path / "v.mp4"
    video.write_bytes(b"\x00" * 100)
    with pytest.raises(LocalizationError, match="egocart train"):
        localize_video(
            video,
            store=store,
            model_dir=tmp_path / "models" / "synthetic" / "none",
            sample_fps=3.0,
            progress=lambda p, s: None,
        )


def test_a_file_that_is_not_a_video_fails_clearly(tmp_path: Path) -> None:
    from worker.localize.video import decode_sampled

    bad = tmp_path / "notes.mp4"
    bad.write_text("this is not a video")
    with pytest.raises(LocalizationError, match="video"):
        decode_sampled(bad, 3.0)


def test_a_pass_that_fails_midway_stops_its_decoding_thread() -> None:
    """The playback writer fails on the third frame (a full disk, say): the job's error is that
    failure, and the thread decoding ahead of the pass is gone with it, not left decoding."""
    import threading

    from backend.domain.spec import StoreSpec
    from tests.browser.stack import demo_model_dir, demo_store_dir

    store_dir = demo_store_dir()
    model_dir = demo_model_dir(store_dir)
    assert model_dir is not None, "the tiny store's model failed to train"
    video = sorted((store_dir / "sessions").glob("*/video.mp4"))[0]
    seen: list[int] = []

    def sink(i: int, t: float, img: object) -> None:
        seen.append(i)
        if len(seen) == 3:
            raise OSError("No space left on device")

    with pytest.raises(OSError, match="No space left"):
        localize_video(
            video,
            store=StoreSpec.load(store_dir / "store.json"),
            model_dir=model_dir,
            sample_fps=3.0,
            progress=lambda p, s: None,
            on_frame=sink,
        )
    assert len(seen) == 3
    assert not [t for t in threading.enumerate() if t.name == "decode-ahead"]
