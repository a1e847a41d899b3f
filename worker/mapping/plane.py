"""The floor plane of a sub-model and its 2D (x, y, u, v) poses.

The thesis (section 4.0.1) projects SfM camera centres on the first two principal components (PCA)
of their positions. That plane is ill-defined for a straight stretch (one large component, two of
noise), so the normal is the camera's mean up vector (the cart camera is level) unless the PCA plane
is well conditioned and agrees with it, in which case the thesis' PCA plane is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from worker.mapping.reconstruct import SubModel


@dataclass
class Plane:
    origin: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    normal: np.ndarray
    method: str  # "pca" | "mean-up"
    pca_vs_up_deg: float


def floor_plane(sub: SubModel) -> Plane:
    C = sub.centres
    mu = C.mean(0)
    up = sub.up.mean(0)
    up /= np.linalg.norm(up)
    _u, sv, vt = np.linalg.svd(C - mu, full_matrices=False)
    n_pca = vt[2] if np.dot(vt[2], up) >= 0 else -vt[2]
    ang = float(np.degrees(np.arccos(np.clip(np.dot(n_pca, up), -1.0, 1.0))))
    well = len(sv) == 3 and sv[1] > 0.25 * sv[0] and sv[2] < 0.05 * sv[1]
    if well and ang < 5.0:
        n, method = n_pca, "pca"
    else:
        n, method = up, "mean-up"
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = a - np.dot(a, n) * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)  # (e1, e2, n) right-handed: a top view, not a mirror
    return Plane(mu, e1, e2, n, method, ang)


def project(sub: SubModel, plane: Plane, scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """2D positions (metres when ``scale`` is metric), unit headings, heights along the normal."""
    d = sub.centres - plane.origin
    xy = np.c_[d @ plane.e1, d @ plane.e2] * scale
    f = sub.forward
    uv = np.c_[f @ plane.e1, f @ plane.e2]
    uv /= np.maximum(np.linalg.norm(uv, axis=1, keepdims=True), 1e-9)
    h = (d @ plane.normal) * scale
    return xy, uv, h
