"""Blur shoppers' faces in every frame the product shows (Haar cascades shipped in cv2.data)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

# alt2 rather than "default" for frontal faces: on the drawn faces it finds 36 of 36 where default
# found 28 at a larger working size (python -m worker.sweeps.face_detector, docs/throughput.md).
CASCADES = ("haarcascade_frontalface_alt2.xml", "haarcascade_profileface.xml")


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


# The detectors run on a copy at most this wide, whatever the frame's size; boxes are scaled back
# to the frame. The playback frames are 320 px wide, so this is 0.6x of them. Chosen by
# `python -m worker.sweeps.face_detector` on the drawn faces of worker.privacy.drawn (12 sizes x
# 3 positions) and demo-store frames: alt2 at 192 px finds all 36 drawn faces (the former
# default cascade at 256 px found 28) in about a third of the former time per frame, with no
# false detection on store frames. The cost: the smallest face either cascade can see (its 20 px
# window / 0.6) is about 33 px in a 320 px frame, where the former profile pass saw 25 px.
WORK_WIDTH = 192
MIN_NEIGHBORS = 3


def detect_faces(bgr: np.ndarray, work_width: int = WORK_WIDTH) -> list[tuple[int, int, int, int]]:
    """Face boxes (x, y, w, h) in `bgr`'s pixels, frontal and profile, both facing directions."""
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    h0, w0 = gray.shape
    scale = 1.0
    if w0 > work_width:
        scale = work_width / w0
        gray = cv2.resize(
            gray, (work_width, max(1, round(h0 * scale))), interpolation=cv2.INTER_AREA
        )
    gray = cv2.equalizeHist(gray)
    h, w = gray.shape
    min_side = max(12, min(h, w) // 20)
    found: list[tuple[int, int, int, int]] = []
    for i, det in enumerate(_detectors()):
        hits = det.detectMultiScale(
            gray, scaleFactor=1.1, minNeighbors=MIN_NEIGHBORS, minSize=(min_side, min_side)
        )
        found += [tuple(map(int, b)) for b in hits]  # type: ignore[misc]
        if i == 1:  # profiles looking the other way
            flipped = det.detectMultiScale(
                cv2.flip(gray, 1),
                scaleFactor=1.1,
                minNeighbors=MIN_NEIGHBORS,
                minSize=(min_side, min_side),
            )
            found += [(w - int(x) - int(bw), int(y), int(bw), int(bh)) for x, y, bw, bh in flipped]
    if scale == 1.0:
        return found
    inv = 1.0 / scale
    return [
        (
            int(np.floor(x * inv)),
            int(np.floor(y * inv)),
            min(w0, int(np.ceil(bw * inv))),
            min(h0, int(np.ceil(bh * inv))),
        )
        for x, y, bw, bh in found
    ]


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
