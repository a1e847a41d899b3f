"""Video decoding at a sampling rate (OpenCV); only sampled frames are converted to pixels."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from worker.localize.errors import LocalizationError


@dataclass
class DecodedVideo:
    frames: list[np.ndarray]  # BGR, resized to the model input when asked
    frame_index: np.ndarray  # source frame index of each sampled frame
    t: np.ndarray  # seconds from video start
    video_fps: float


def decode_sampled(
    path: Path,
    sample_fps: float,
    resize_hw: tuple[int, int] | None = None,
    progress: Callable[[float], None] | None = None,
) -> DecodedVideo:
    """Decode `path`, keeping one frame per 1/sample_fps seconds (grab skips the rest cheaply)."""
    if not Path(path).exists():
        raise LocalizationError(f"video not found: {path}")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise LocalizationError(f"cannot open video {path}: not a readable video file")
    fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    if not np.isfinite(fps) or fps <= 0 or fps > 1000:
        raise LocalizationError(f"video {path} reports no usable frame rate")
    total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    frames: list[np.ndarray] = []
    idx: list[int] = []
    i = 0
    next_slot = 0
    try:
        while True:
            if not cap.grab():
                break
            slot = int(np.floor(i / fps * sample_fps + 1e-9))
            if slot >= next_slot:
                ok, img = cap.retrieve()
                if not ok or img is None:
                    break
                if resize_hw is not None and img.shape[:2] != resize_hw:
                    img = cv2.resize(
                        img, (resize_hw[1], resize_hw[0]), interpolation=cv2.INTER_AREA
                    )
                frames.append(img)
                idx.append(i)
                next_slot = slot + 1
                if progress is not None and total > 0 and len(idx) % 25 == 0:
                    progress(min(1.0, i / total))
            i += 1
    finally:
        cap.release()
    if not frames:
        raise LocalizationError(f"video {path} has no decodable frames")
    fi = np.asarray(idx, np.int64)
    return DecodedVideo(frames=frames, frame_index=fi, t=fi / fps, video_fps=fps)
