"""Keyframes of a mapping video chosen by image motion alone (optical flow), no poses.

A frame is kept when the 75th-percentile displacement of corners tracked since the last kept frame
reaches ``min_flow_px`` (about 0.15 m of travel or 6 deg of turn at f = 160 px), when too few corners
survive (a fast turn), or when ``max_gap`` frames passed and the image moved at all. Still stretches
give no keyframes; dark or blurred frames are skipped and reported as spans.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from worker.video.decode import iter_ahead


@dataclass
class Keyframes:
    run_id: str
    fps: float
    n_frames: int
    width: int
    height: int
    indices: list[int] = field(default_factory=list)  # video frame index of each keyframe
    images: list[Path] = field(default_factory=list)  # JPEGs written for SfM
    bad_spans: list[tuple[int, int, str]] = field(default_factory=list)  # [a, b) frames, reason


def _bad_reason(gray: np.ndarray) -> str | None:
    if float(gray.mean()) < 18.0:
        return "too dark"
    if float(cv2.Laplacian(gray, cv2.CV_32F).var()) < 8.0:
        return "blurred or blank"
    return None


@dataclass(frozen=True)
class KeyframeRule:
    """Keep a frame when the 75th-percentile optical flow since the last keyframe reaches
    ``min_flow_px``, or ``max_gap`` frames passed with at least ``still_flow_px`` of flow."""

    min_flow_px: float = 10.0
    max_gap: int = 4
    still_flow_px: float = 1.0


KEYFRAMES = KeyframeRule()


def _frames(
    cap: cv2.VideoCapture, max_frames: int | None
) -> Iterator[tuple[int, np.ndarray, np.ndarray, str | None]]:
    """(index, BGR frame, grey frame, why it is unusable or None) of each decoded frame."""
    i = -1
    while max_frames is None or i + 1 < max_frames:
        ok, frame = cap.read()
        if not ok:
            return
        i += 1
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        yield i, frame, gray, _bad_reason(gray)


def select_keyframes(
    video: Path,
    out_dir: Path,
    run_id: str,
    rule: KeyframeRule = KEYFRAMES,
    max_frames: int | None = None,
    decode_ahead: bool = True,
) -> Keyframes:
    """Keyframes of ``video`` (its first ``max_frames`` frames when given) as JPEGs in
    ``out_dir``, with the dark or blank stretches as bad spans. ``decode_ahead``: decoding,
    the grey image and the dark / blank test run on a thread a few frames ahead of the optical
    flow (OpenCV releases the GIL), with the same frames in the same order."""
    min_flow_px, max_gap, still_flow_px = rule.min_flow_px, rule.max_gap, rule.still_flow_px
    cap = cv2.VideoCapture(str(video))
    if not cap.isOpened():
        raise ValueError(f"{video}: cannot be decoded as a video")
    fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0) or 10.0
    out_dir.mkdir(parents=True, exist_ok=True)
    kf = Keyframes(run_id, fps, 0, 0, 0)
    last_gray: np.ndarray | None = None
    last_pts: np.ndarray | None = None
    last_i = -1
    bad_start, bad_reason = -1, ""
    i = -1
    frames = _frames(cap, max_frames)
    for i, frame, gray, reason in iter_ahead(frames, depth=16) if decode_ahead else frames:
        kf.height, kf.width = gray.shape
        if reason is not None:
            if bad_start < 0:
                bad_start, bad_reason = i, reason
            continue
        if bad_start >= 0:
            kf.bad_spans.append((bad_start, i, bad_reason))
            bad_start = -1
            last_gray = None  # the view after a bad stretch starts a new chain
        keep = last_gray is None
        if not keep:
            assert last_gray is not None
            if last_pts is None or len(last_pts) < 20:
                keep = True
            else:
                nxt, st, _err = cv2.calcOpticalFlowPyrLK(
                    last_gray,
                    gray,
                    last_pts,
                    None,
                    winSize=(21, 21),
                    maxLevel=3,  # type: ignore[call-overload]
                )
                good = st.ravel() == 1
                if good.mean() < 0.5:
                    keep = True
                else:
                    d = np.linalg.norm((nxt - last_pts).reshape(-1, 2)[good], axis=1)
                    flow = float(np.percentile(d, 75))
                    keep = flow >= min_flow_px or (i - last_i >= max_gap and flow >= still_flow_px)
        if keep:
            path = out_dir / f"{run_id}_{i:06d}.jpg"
            cv2.imwrite(str(path), frame, [cv2.IMWRITE_JPEG_QUALITY, 95])
            kf.indices.append(i)
            kf.images.append(path)
            last_gray, last_i = gray, i
            last_pts = cv2.goodFeaturesToTrack(gray, 300, 0.01, 7)
    cap.release()
    if bad_start >= 0:
        kf.bad_spans.append((bad_start, i + 1, bad_reason))
    kf.n_frames = i + 1
    if kf.n_frames == 0:
        raise ValueError(f"{video}: no frames could be decoded")
    return kf
