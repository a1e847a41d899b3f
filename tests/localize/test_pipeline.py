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
