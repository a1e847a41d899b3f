"""A drawn face that face detectors find (no photos of people in the repo); the privacy tests
and `python -m worker.sweeps.face_detector` use it."""

from __future__ import annotations

import cv2
import numpy as np


def face_image(scale: float = 1.0, size: tuple[int, int] = (320, 240)) -> np.ndarray:
    w, h = size
    img = np.full((h, w, 3), (90, 110, 130), np.uint8)
    cx, cy, s = w // 2, h // 2, scale
    cv2.ellipse(img, (cx, cy), (int(60 * s), int(80 * s)), 0, 0, 360, (150, 180, 220), -1)
    for dx in (-25, 25):
        cv2.ellipse(
            img,
            (cx + int(dx * s), cy - int(20 * s)),
            (int(14 * s), int(8 * s)),
            0,
            0,
            360,
            (40, 40, 40),
            -1,
        )
        cv2.line(
            img,
            (cx + int((dx - 15) * s), cy - int(38 * s)),
            (cx + int((dx + 15) * s), cy - int(38 * s)),
            (30, 30, 30),
            max(1, int(5 * s)),
        )
    cv2.ellipse(
        img, (cx, cy + int(10 * s)), (int(8 * s), int(16 * s)), 0, 0, 360, (130, 160, 200), -1
    )
    cv2.ellipse(
        img, (cx, cy + int(40 * s)), (int(25 * s), int(9 * s)), 0, 0, 360, (60, 60, 140), -1
    )
    return cv2.GaussianBlur(img, (5, 5), 0)
