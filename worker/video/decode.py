"""Decode a video at a sampling rate, yielding (frame index, seconds, BGR frame)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np


def sample_indices(fps: float, frame_count: int, sample_fps: float) -> list[int]:
    """Source frame indices to keep so that about sample_fps frames per second remain."""
    if fps <= 0 or frame_count <= 0:
        return []
    step = max(fps / sample_fps, 1.0)
    out: list[int] = []
    k = 0.0
    while round(k) < frame_count:
        idx = round(k)
        if not out or idx != out[-1]:
            out.append(idx)
        k += step
    return out


def iter_sampled_frames(path: Path, sample_fps: float) -> Iterator[tuple[int, float, np.ndarray]]:
    """Frames at about sample_fps, read sequentially (grab() skips decoding of dropped frames)."""
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    if not cap.isOpened():
        raise ValueError(f"cannot open {path}")
    try:
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        if fps <= 0:
            raise ValueError(f"{path}: unknown frame rate")
        step = max(fps / sample_fps, 1.0)
        next_keep = 0.0
        idx = 0
        while True:
            if idx >= round(next_keep):
                ok, frame = cap.read()
                if not ok:
                    break
                yield idx, idx / fps, frame
                next_keep += step
            elif not cap.grab():
                break
            idx += 1
    finally:
        cap.release()
