"""Blur shoppers' faces in every frame the product shows (Haar cascades shipped in cv2.data)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

CASCADES = ("haarcascade_frontalface_default.xml", "haarcascade_profileface.xml")


@lru_cache(maxsize=1)
def _detectors() -> tuple[cv2.CascadeClassifier, ...]:
    out = []
    for name in CASCADES:
        path = Path(cv2.data.haarcascades) / name  # type: ignore[attr-defined]
        det = cv2.CascadeClassifier(str(path))
        if det.empty():
            raise RuntimeError(f"face detector {path} could not be loaded")
        out.append(det)
    return tuple(out)


def detect_faces(bgr: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Face boxes (x, y, w, h), frontal and profile, both facing directions."""
    gray = cv2.equalizeHist(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))
    h, w = gray.shape
    min_side = max(12, min(h, w) // 20)
    boxes: list[tuple[int, int, int, int]] = []
    for i, det in enumerate(_detectors()):
        found = det.detectMultiScale(
            gray, scaleFactor=1.1, minNeighbors=4, minSize=(min_side, min_side)
        )
        boxes += [tuple(map(int, b)) for b in found]  # type: ignore[misc]
        if i == 1:  # profiles looking the other way
            flipped = det.detectMultiScale(
                cv2.flip(gray, 1), scaleFactor=1.1, minNeighbors=4, minSize=(min_side, min_side)
            )
            boxes += [(w - int(x) - int(bw), int(y), int(bw), int(bh)) for x, y, bw, bh in flipped]
    return boxes


def _grow_and_merge(
    boxes: list[tuple[int, int, int, int]], w: int, h: int
) -> list[tuple[int, int, int, int]]:
    """Grow each box a quarter on every side (hair and ears identify people too), merge overlaps."""
    rects = [
        [
            max(0, x - bw // 4),
            max(0, y - bh // 4),
            min(w, x + bw + bw // 4),
            min(h, y + bh + bh // 4),
        ]
        for x, y, bw, bh in boxes
    ]
    merged = True
    while merged:
        merged = False
        for i in range(len(rects)):
            for j in range(i + 1, len(rects)):
                a, b = rects[i], rects[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    rects[i] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                    del rects[j]
                    merged = True
                    break
            if merged:
                break
    return [(r[0], r[1], r[2], r[3]) for r in rects]


def blur_faces(bgr: np.ndarray) -> tuple[np.ndarray, int]:
    """A copy of the frame with every detected face obscured, and how many were found."""
    out = bgr.copy()
    boxes = detect_faces(bgr)
    h, w = out.shape[:2]
    for x0, y0, x1, y1 in _grow_and_merge(boxes, w, h):
        roi = bgr[y0:y1, x0:x1]
        if roi.size == 0:
            continue
        # Fill with the region's mean colour: a Gaussian blur keeps enough light/dark
        # structure that the detector itself still finds the face, so nor would it anonymise.
        out[y0:y1, x0:x1] = roi.reshape(-1, roi.shape[-1]).mean(axis=0).astype(np.uint8)
    return out, len(boxes)
