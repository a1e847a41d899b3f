"""Blur shoppers' faces in every frame the product shows (MediaPipe's BlazeFace detectors)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from worker.privacy.blazeface import FULL_RANGE, SHORT_RANGE, Detector

# Both of MediaPipe's BlazeFace models, every box of either kept. A box scoring at least SURE
# (MediaPipe's own default threshold) is kept as it is; one scoring from THRESHOLD up gets a
# second look: the crop around it, ZOOM times its size, goes through both models again at their
# input size, and the box is kept if either then scores at least SURE. Small faces get more
# pixels in that look and score higher; the patterns that fool the detectors in a store (the far
# end of an aisle) do not. Chosen by `python -m worker.sweeps.face_detector` on the drawn faces
# of worker.privacy.drawn, on real faces pasted into demo-store frames (924 pastes of 7 faces at
# 16-200 px wide, turned, mirrored and dimmed) and on demo session frames (docs/throughput.md):
# 88 % of the real faces covered (all from 48 px wide; the Haar cascades used before: 39 %, at
# most 61 % at any size), all 36 drawn ones, a box on 6 % of the session frames (which show no
# person; 28 % without the second look), in about a quarter of the cascades' time. Each model sees
# a letterboxed copy at its own input size (192 and 128 px), so the work per frame is bounded
# whatever the video's resolution, and the boxes come back in the frame's pixels.
MODELS = (FULL_RANGE, SHORT_RANGE)
THRESHOLD = 0.3
SURE = 0.5
ZOOM = 3.0


@lru_cache(maxsize=1)
def _detectors() -> tuple[Detector, ...]:
    return tuple(Detector(m) for m in MODELS)


def second_look(bgr: np.ndarray, box: tuple[int, int, int, int], zoom: float = ZOOM) -> float:
    """The best face score of any model on the crop `zoom` times the box's size around it."""
    x, y, w, h = box
    cx, cy, half = x + w / 2, y + h / 2, max(w, h) * zoom / 2
    x0, y0 = max(0, int(cx - half)), max(0, int(cy - half))
    x1, y1 = min(bgr.shape[1], int(cx + half)), min(bgr.shape[0], int(cy + half))
    crop = bgr[y0:y1, x0:x1]
    if crop.size == 0:
        return 0.0
    return max(float(det.scores_and_boxes(crop)[0].max()) for det in _detectors())


def detect_faces(
    bgr: np.ndarray, threshold: float = THRESHOLD, sure: float = SURE, zoom: float = ZOOM
) -> list[tuple[int, int, int, int]]:
    """Face boxes (x, y, w, h) in `bgr`'s pixels, from every model (zoom 0: no second look,
    every box from `threshold` up kept)."""
    out = []
    for det in _detectors():
        for x, y, w, h, score in det.detect(bgr, threshold):
            if score >= sure or zoom <= 0 or second_look(bgr, (x, y, w, h), zoom) >= sure:
                out.append((x, y, w, h))
    return out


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
