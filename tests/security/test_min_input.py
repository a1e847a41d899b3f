"""Videos too short to be a cart session fail at probe, in words; a short real clip passes."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.support.videos import write_video
from worker.video.probe import VideoRejected, probe


@pytest.mark.parametrize(
    ("frames", "fps", "words"),
    [
        (1, 10.0, "1 frame (0.1 s"),
        (20, 10.0, "20 frames (2.0 s"),
        (8, 3.0, "8 frames (2.7 s, 8 sampled at 3 fps)"),
    ],
)
def test_a_too_short_video_is_rejected_with_its_length(
    tmp_path: Path, frames: int, fps: float, words: str
) -> None:
    path = write_video(tmp_path / "clip.mp4", frames=frames, fps=fps)
    min_frames = 9 if frames == 8 else 6
    with pytest.raises(VideoRejected) as err:
        probe(path, sample_fps=3.0, min_sampled_frames=min_frames)
    msg = str(err.value)
    assert msg.startswith("the video is too short to localize"), msg
    assert words in msg, msg
    assert "needs at least 2.5 s" in msg


def test_a_three_second_clip_is_long_enough(tmp_path: Path) -> None:
    info = probe(write_video(tmp_path / "ok.mp4", frames=30, fps=10.0), sample_fps=3.0)
    assert info.frame_count == 30 and info.duration_s == pytest.approx(3.0)


def test_fewer_sampled_frames_than_the_smoother_needs_is_rejected(tmp_path: Path) -> None:
    # 3 s is long enough, but at 1 sampled frame per second it gives 4 frames, not 6
    path = write_video(tmp_path / "slow.mp4", frames=30, fps=10.0)
    with pytest.raises(VideoRejected, match="4 sampled at 1 fps"):
        probe(path, sample_fps=1.0)
