"""One frame sampler: the trajectory's frames are the playback frames, at any source rate."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from worker.localize.video import decode_sampled
from worker.video.decode import is_sampled, iter_sampled_frames, sample_indices
from worker.video.thumbnails import write_session_frames


def _write_video(path: Path, fps: float, n: int, size: tuple[int, int] = (160, 120)) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, size)
    assert writer.isOpened()
    for i in range(n):
        img = np.full((size[1], size[0], 3), (i * 11) % 250, np.uint8)
        cv2.putText(img, str(i), (10, 60), cv2.FONT_HERSHEY_SIMPLEX, 1.2, (255, 255, 255), 2)
        writer.write(img)
    writer.release()


def test_the_rule_keeps_the_first_frame_of_every_slot() -> None:
    assert sample_indices(10.0, 20, 3.0) == [0, 4, 7, 10, 14, 17]
    assert sample_indices(3.0, 5, 3.0) == [0, 1, 2, 3, 4], "a slow video keeps every frame"
    assert sample_indices(2.0, 4, 3.0) == [0, 1, 2, 3]
    # 29.97 fps at 3 fps: one frame per ~10, never two in one third of a second.
    idx = sample_indices(30000 / 1001, 300, 3.0)
    assert len(idx) == 30 and idx[:3] == [0, 10, 20]
    assert all(9 <= b - a <= 11 for a, b in itertools.pairwise(idx))
    assert [i for i in range(50) if is_sampled(i, 10.0, 3.0)] == sample_indices(10.0, 50, 3.0)


@pytest.mark.parametrize(("fps", "n"), [(10.0, 40), (30000 / 1001, 120)])
def test_trajectory_frames_are_the_playback_frames(tmp_path: Path, fps: float, n: int) -> None:
    video = tmp_path / "cart.mp4"
    _write_video(video, fps, n)
    cap = cv2.VideoCapture(str(video))
    reported_fps = cap.get(cv2.CAP_PROP_FPS)
    cap.release()
    assert abs(reported_fps - fps) < 0.01

    decoded = decode_sampled(video, 3.0, (64, 64))  # what localization and training see
    write_session_frames(video, tmp_path / "frames", sample_fps=3.0)
    index = json.loads((tmp_path / "frames" / "index.json").read_text())
    playback = [e["frame_index"] for e in index]

    assert decoded.frame_index.tolist() == playback
    assert playback == sample_indices(reported_fps, n, 3.0)
    assert len(playback) == int(np.floor((n - 1) * 3.0 / fps + 1e-9)) + 1
    assert [e["t"] for e in index] == pytest.approx(decoded.t.tolist(), abs=1e-3)
    # Each kept image really is that source frame (its grey level encodes the index).
    for i, _t, frame in iter_sampled_frames(video, 3.0):
        assert abs(float(np.median(frame[100:, :, 0])) - (i * 11) % 250) <= 5


def test_decoding_ahead_gives_the_same_frames_and_its_errors_and_stops_with_the_caller(
    tmp_path: Path,
) -> None:
    """The localize pass decodes on its own thread: the same frames in the same order, a broken
    video's error raised in the caller, and a caller that stops early leaves no thread behind."""
    import threading

    from worker.video.decode import DecodeError, ahead_depth, iter_sampled_ahead

    # at most 128 MB of full frames wait: 32 small ones, 21 at 1080p, never fewer than 4
    assert (ahead_depth(320, 240), ahead_depth(1920, 1080), ahead_depth(7680, 4320)) == (32, 21, 4)

    video = tmp_path / "cart.mp4"
    _write_video(video, 30000 / 1001, 120)
    plain = [(i, t, f) for i, t, f in iter_sampled_frames(video, 3.0)]
    ahead = list(iter_sampled_ahead(video, 3.0, lambda f: f[::2, ::2].copy(), depth=2))
    assert [(i, t) for i, t, _f, _s in ahead] == [(i, t) for i, t, _f in plain]
    for (_i, _t, f, small), (_, _, f0) in zip(ahead, plain, strict=True):
        assert np.array_equal(f, f0) and small.shape == (60, 80, 3)

    broken = tmp_path / "broken.mp4"
    broken.write_bytes(b"not a video at all" * 100)
    with pytest.raises(DecodeError, match="cannot open"):
        list(iter_sampled_ahead(broken, 3.0, lambda f: f))

    def fails(f: np.ndarray) -> np.ndarray:
        raise RuntimeError("prepare failed")

    with pytest.raises(RuntimeError, match="prepare failed"):
        list(iter_sampled_ahead(video, 3.0, fails))

    it = iter_sampled_ahead(video, 3.0, lambda f: f, depth=1)
    assert next(it)[0] == 0
    it.close()  # the caller stops after one frame, the decoder a frame or two ahead
    assert not [t for t in threading.enumerate() if t.name == "decode-ahead"]
