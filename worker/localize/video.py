"""Sampled frames for the model, collected from the one sampler in worker.video.decode."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from worker.localize.errors import LocalizationError
from worker.video.decode import DecodeError, iter_sampled_frames, open_video


@dataclass
class DecodedVideo:
    frames: list[np.ndarray]  # BGR, resized to the model input when asked
    frame_index: np.ndarray  # source frame index of each sampled frame
    t: np.ndarray  # seconds from video start
    video_fps: float


def resize_for_model(img: np.ndarray, resize_hw: tuple[int, int] | None) -> np.ndarray:
    if resize_hw is None or img.shape[:2] == resize_hw:
        return img
    return cv2.resize(img, (resize_hw[1], resize_hw[0]), interpolation=cv2.INTER_AREA)


def decode_sampled(
    path: Path,
    sample_fps: float,
    resize_hw: tuple[int, int] | None = None,
    progress: Callable[[float], None] | None = None,
    on_frame: Callable[[int, float, np.ndarray], None] | None = None,
) -> DecodedVideo:
    """Decode `path` at `sample_fps` (see worker.video.decode for the sampling rule).

    `on_frame(index, seconds, full_resolution_bgr)` sees every kept frame before it is resized
    for the model, so one pass also feeds the playback frames and face detection.
    """
    try:
        cap, fps, total = open_video(Path(path))
        cap.release()
        frames: list[np.ndarray] = []
        idx: list[int] = []
        for i, t, img in iter_sampled_frames(Path(path), sample_fps):
            if on_frame is not None:
                on_frame(i, t, img)
            frames.append(resize_for_model(img, resize_hw))
            idx.append(i)
            if progress is not None and total > 0 and len(idx) % 25 == 0:
                progress(min(1.0, i / total))
    except DecodeError as exc:
        raise LocalizationError(str(exc)) from exc
    if not frames:
        raise LocalizationError(f"video {path} has no decodable frames")
    fi = np.asarray(idx, np.int64)
    return DecodedVideo(frames=frames, frame_index=fi, t=fi / fps, video_fps=fps)
