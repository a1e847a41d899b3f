"""The thesis' metrics: position error (m), orientation error (degrees), zone accuracy."""

from __future__ import annotations

import numpy as np


def position_errors(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.asarray(pred) - np.asarray(gt), axis=1)


def orientation_errors_deg(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Angle between heading vectors in degrees (inputs need not be unit length)."""
    p = np.asarray(pred, np.float64)
    g = np.asarray(gt, np.float64)
    p = p / np.maximum(np.linalg.norm(p, axis=1, keepdims=True), 1e-12)
    g = g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
    return np.degrees(np.arccos(np.clip((p * g).sum(1), -1.0, 1.0)))


def summarize(
    pred_xy: np.ndarray | None,
    pred_uv: np.ndarray | None,
    gt_xy: np.ndarray,
    gt_uv: np.ndarray,
    pred_zone: np.ndarray | None = None,
    gt_zone: np.ndarray | None = None,
) -> dict[str, float | None]:
    """Mean/median position and orientation error and zone accuracy (None where not produced)."""
    out: dict[str, float | None] = {
        "pos_mean_m": None,
        "pos_median_m": None,
        "ori_mean_deg": None,
        "ori_median_deg": None,
        "zone_acc_pct": None,
    }
    if pred_xy is not None:
        pe = position_errors(pred_xy, gt_xy)
        out["pos_mean_m"], out["pos_median_m"] = float(pe.mean()), float(np.median(pe))
    if pred_uv is not None:
        oe = orientation_errors_deg(pred_uv, gt_uv)
        out["ori_mean_deg"], out["ori_median_deg"] = float(oe.mean()), float(np.median(oe))
    if pred_zone is not None and gt_zone is not None:
        out["zone_acc_pct"] = float(100.0 * np.mean(np.asarray(pred_zone) == np.asarray(gt_zone)))
    return out


def oracle_nearest(
    train_xy: np.ndarray,
    train_uv: np.ndarray,
    test_xy: np.ndarray,
    test_uv: np.ndarray,
    alpha: float,
) -> np.ndarray:
    """Thesis eq. 4.1: index of the training pose minimizing α·d_p (m) + (1−α)·d_o (degrees)."""
    out = np.empty(len(test_xy), np.int64)
    tu = train_uv / np.maximum(np.linalg.norm(train_uv, axis=1, keepdims=True), 1e-12)
    for s in range(0, len(test_xy), 512):
        q, qu = test_xy[s : s + 512], test_uv[s : s + 512]
        qu = qu / np.maximum(np.linalg.norm(qu, axis=1, keepdims=True), 1e-12)
        dp = np.linalg.norm(q[:, None, :] - train_xy[None], axis=2)
        do = np.degrees(np.arccos(np.clip(qu @ tu.T, -1, 1)))
        out[s : s + len(q)] = np.argmin(alpha * dp + (1 - alpha) * do, axis=1)
    return out
