"""Blur shoppers' faces in every frame the product shows (MediaPipe's BlazeFace detectors)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from worker.privacy.blazeface import FULL_RANGE, SHORT_RANGE, Detector

# Both of MediaPipe's BlazeFace models, every box of either kept, at a face score of at least
# 0.3 (MediaPipe's own default is 0.5). Chosen by `python -m worker.sweeps.face_detector` on the
# drawn faces of worker.privacy.drawn and on real faces pasted into demo-store frames (924
# pastes of 7 faces at 16-200 px wide, turned, mirrored and dimmed; docs/throughput.md): it
# covers 89 % of the real faces (100 % from 48 px wide, the Haar cascades used before: 39 %,
# at most 61 % at any size) and all 36 drawn ones, in about a sixth of the cascades' time. The
# price of the low threshold is a few blurred patches on shelves (13 boxes on 40 store frames),
# which the product can afford; a missed face it cannot. Each model sees a letterboxed copy of
# the frame at its own input size (192 and 128 px), so the work per frame is bounded whatever
# the video's resolution, and the boxes come back in the frame's pixels.
MODELS = (FULL_RANGE, SHORT_RANGE)
THRESHOLD = 0.3


@lru_cache(maxsize=1)
def _detectors() -> tuple[Detector, ...]:
    return tuple(Detector(m) for m in MODELS)


def detect_faces(bgr: np.ndarray, threshold: float = THRESHOLD) -> list[tuple[int, int, int, int]]:
    """Face boxes (x, y, w, h) in `bgr`'s pixels, from every model."""
    return [box[:4] for det in _detectors() for box in det.detect(bgr, threshold)]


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
