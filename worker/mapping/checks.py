"""Checks per sub-model that need no ground truth, and cuts at the breaks they find.

* depth scale: the median ratio of the depth channel to SfM depth per keyframe must stay within
  ``scale_tol`` of the piece's scale (a scale jump or drift means the model is wrong there);
* heading continuity: between consecutive keyframes the heading cannot turn faster than a cart can;
* position continuity: no jump faster than a cart drives;
* level camera: height above the plane and tilt of the up vector stay small.
"""

from __future__ import annotations

import itertools

import numpy as np

from backend.domain.placement import Piece
from worker.mapping.plane import floor_plane, project
from worker.mapping.reconstruct import SubModel

MAX_TURN_RPS = 1.6  # rad/s: faster than any cart turn (1.0 in place)
MAX_SPEED_MPS = 2.0


def _rolling_median(a: np.ndarray, k: int = 5) -> np.ndarray:
    out = np.empty_like(a)
    for i in range(len(a)):
        w = a[max(0, i - k // 2) : i + k // 2 + 1]
        w = w[np.isfinite(w)]
        out[i] = np.median(w) if len(w) else np.nan
    return out


def scale_cuts(ratio: np.ndarray, tol: float) -> list[int]:
    """Positions where the smoothed depth scale leaves the running piece scale by more than tol."""
    sm = _rolling_median(ratio)
    cuts: list[int] = []
    start, out_run = 0, 0
    for i in range(len(sm)):
        if not np.isfinite(sm[i]):
            continue
        ref = np.nanmedian(sm[start : i + 1]) if i > start else sm[i]
        if abs(sm[i] / ref - 1.0) > tol:
            out_run += 1
            if out_run >= 3:
                cut = i - 2
                cuts.append(cut)
                start, out_run = cut, 0
        else:
            out_run = 0
    return cuts


def check_and_cut(
    run_id: str,
    sub: SubModel,
    fps: float,
    scale_tol: float = 0.05,
    min_keyframes: int = 8,
) -> tuple[list[Piece], list[tuple[int, int, str]]]:
    """Checked pieces of one sub-model, and the frame spans dropped (with the reason)."""
    dropped: list[tuple[int, int, str]] = []
    has_depth = bool(np.isfinite(sub.depth_ratio).sum() >= max(3, len(sub.frames) // 3))
    cuts: dict[int, str] = {}
    if has_depth:
        cuts.update({c: "depth scale jump" for c in scale_cuts(sub.depth_ratio, scale_tol)})
    # continuity on the whole sub-model in its own units, made metric by the depth scale
    plane = floor_plane(sub)
    xy, uv, _h = project(sub, plane, 1.0)
    dt = np.diff(sub.frames) / fps
    dth = np.abs(np.angle(np.exp(1j * np.diff(np.arctan2(uv[:, 1], uv[:, 0])))))
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    if has_depth:  # metric steps at the local scale (a scale jump is cut above, not here)
        local = _rolling_median(sub.depth_ratio, 9)
        local = np.where(np.isfinite(local), local, np.nanmedian(sub.depth_ratio))
        step = step * np.minimum(local[:-1], local[1:])
    for k in np.flatnonzero(dth > MAX_TURN_RPS * dt + np.radians(10)):
        cuts[int(k) + 1] = "heading jump"
    if has_depth:
        for k in np.flatnonzero(step > MAX_SPEED_MPS * dt + 0.3):
            cuts[int(k) + 1] = "position jump"
    bounds = [0, *sorted(c for c in cuts if 0 < c < len(sub.frames)), len(sub.frames)]
    pieces = []
    todo = list(itertools.pairwise(bounds))
    while todo:
        a, b = todo.pop(0)
        if b - a < min_keyframes:
            why = cuts.get(a, cuts.get(b, "break"))
            dropped.append((int(sub.frames[a]), int(sub.frames[b - 1]) + 1, f"too short ({why})"))
            continue
        part = sub.subset(np.arange(a, b))
        pl = floor_plane(part)
        ok = np.isfinite(part.depth_ratio)
        scale = (
            float(np.median(part.depth_ratio[ok])) if has_depth and ok.sum() >= 3 else float("nan")
        )
        pxy, puv, ph = project(part, pl, scale if np.isfinite(scale) else 1.0)
        if np.isfinite(scale):
            # the same speed limit at the piece's own scale: one degenerate camera far off (its
            # depth ratio tiny, so the local-scale test above let it pass) put a keyframe 121 km
            # from the rest of its piece on the egocart tours
            fast = np.flatnonzero(
                np.linalg.norm(np.diff(pxy, axis=0), axis=1)
                > MAX_SPEED_MPS * np.diff(part.frames) / fps + 0.3
            )
            if len(fast):
                for c in fast + 1:
                    cuts.setdefault(a + int(c), "position jump")
                inner = [a, *(a + int(c) for c in fast + 1), b]
                todo[:0] = list(itertools.pairwise(inner))
                continue
        tilt = np.degrees(
            np.arccos(np.clip(part.up @ pl.normal / np.linalg.norm(part.up, axis=1), -1, 1))
        )
        spread = (
            float(np.nanstd(part.depth_ratio[ok] / scale)) if np.isfinite(scale) else float("nan")
        )
        pieces.append(
            Piece(
                run_id,
                part.frames.copy(),
                pxy,
                puv,
                scale,
                {
                    "keyframes": int(b - a),
                    "plane": pl.method,
                    "pca_vs_up_deg": round(pl.pca_vs_up_deg, 2),
                    "scale_spread_pct": round(100 * spread, 2) if np.isfinite(spread) else "n/a",
                    "height_std_m": round(float(np.std(ph)), 3) if np.isfinite(scale) else "n/a",
                    "tilt_p90_deg": round(float(np.percentile(tilt, 90)), 2),
                    "reproj_px": round(part.reproj_px, 3),
                },
            )
        )
    return pieces, dropped
