"""Real video files written with OpenCV for tests."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def write_video(
    path: Path, *, frames: int = 30, fps: float = 10.0, size=(160, 120), fourcc="mp4v"
) -> Path:  # type: ignore[no-untyped-def]
    """A moving-gradient clip; mp4v in .mp4 by default."""
    w, h = size
    out = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*fourcc), fps, (w, h))
    assert out.isOpened(), f"cannot write {path}"
    xx, yy = np.meshgrid(np.arange(w), np.arange(h))
    for i in range(frames):
        img = np.stack([(xx + 5 * i) % 256, (yy + 3 * i) % 256, np.full_like(xx, 128)], axis=-1)
        out.write(img.astype(np.uint8))
    out.release()
    return path
