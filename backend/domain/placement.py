"""Pieces of a mapping run and their placement on the floor plan: the data and the admin's fit.

Shared by the worker (which finds pieces by Structure from Motion and places them by a search over
the plan, `worker/mapping/`) and the API (which applies an admin's point pairs while the admin
watches the residual), so it is numpy only. The placement file written by `egocart map` stores each
piece and its placement as JSON; `piece_from_doc` and `placement_json` are its two directions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from backend.domain.spec import StoreSpec
from backend.domain.zones import points_in_polygon

# an admin's points that a piece's own path fits worse than this (mean metres) do not place it:
# the path from the video is wrong there (a depth scale or a bend that SfM got wrong), or a click
# is. The fit is kept as the piece's candidate and the piece keeps what it had; the store page
# says so. Chosen by worker/sweeps/chain_trust.py (``points_max_residual_m``); see
# docs/onboarding.md
POINTS_MAX_RESIDUAL_M = 0.5


@dataclass
class Piece:
    """A checked stretch of one run in its own metric 2D frame."""

    run_id: str
    frames: np.ndarray  # video frame indices of its keyframes
    xy: np.ndarray  # (N, 2) metres, local frame
    uv: np.ndarray  # (N, 2) unit headings, local frame
    scale: float  # metres per SfM unit (nan: no depth)
    checks: dict[str, float | str | int] = field(default_factory=dict)


@dataclass
class Placement:
    R: np.ndarray
    t: np.ndarray
    # "entrance" | "chain" | "chain-back" (before a later piece) | "search" | "points" | "moved"
    # (the admin's drag/turn)
    method: str
    cost: float
    blocked_frac: float
    scan_m: float
    margin: float  # cost gap to the best pose more than a metre away (inf: none that good)
    residual_m: float = float("nan")  # admin points only
    notes: list[str] = field(default_factory=list)

    def apply(self, xy: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return xy @ self.R.T + self.t, uv @ self.R.T


def fit_points(piece: Piece, pairs: list[tuple[int, float, float]]) -> Placement:
    """Rigid (depth scale known) or similarity fit from admin points: (keyframe frame, x, y).

    The returned placement's ``blocked_frac`` is NaN: the caller scores it against its plan.
    """
    idx = {int(f): i for i, f in enumerate(piece.frames)}
    use = [(idx[f], x, y) for f, x, y in pairs if f in idx]
    if len(use) < 2:
        raise ValueError("need at least two points on keyframes of the piece")
    P = np.array([piece.xy[i] for i, _x, _y in use])
    Q = np.array([[x, y] for _i, x, y in use])
    mp, mq = P.mean(0), Q.mean(0)
    U, S, Vt = np.linalg.svd((Q - mq).T @ (P - mp))
    D = np.eye(2)
    if np.linalg.det(U @ Vt) < 0:
        D[1, 1] = -1
    R = U @ D @ Vt
    s = 1.0
    if not np.isfinite(piece.scale):  # no depth: the points give the scale too
        s = float(np.trace(np.diag(S) @ D) / ((P - mp) ** 2).sum())
    t = mq - s * R @ mp
    res = float(np.mean(np.linalg.norm((s * (P @ R.T)) + t - Q, axis=1)))
    nan = float("nan")
    return Placement(s * R, t, "points", nan, nan, nan, nan, res)


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of consecutive True values in ``mask``, in order."""
    m = np.r_[False, np.asarray(mask, bool), False]
    edges = np.flatnonzero(m[1:] != m[:-1])
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def heading_vs_travel_deg(xy: np.ndarray, uv: np.ndarray, chord_m: float = 0.4) -> np.ndarray:
    """Per keyframe of a path, the angle (deg, 0-180) between the camera's heading and the
    direction the path moves there: the chord from the keyframes about ``chord_m / 2`` before to
    ``chord_m / 2`` after it. NaN where the path moves less than that (a stop, a turn on the
    spot, either end). A cart's camera looks where the cart rolls, in any frame the path is
    drawn in (a rotation, shift or scale turns both alike), so this needs no placement."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    n = len(xy)
    out = np.full(n, np.nan)
    if n < 3:
        return out
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))]
    lo = np.searchsorted(s, s - chord_m / 2, side="right") - 1
    hi = np.searchsorted(s, s + chord_m / 2, side="left")
    ok = (lo >= 0) & (hi < n)
    i = np.flatnonzero(ok)
    d = xy[hi[i]] - xy[lo[i]]
    length = np.linalg.norm(d, axis=1)
    moving = length >= 0.75 * chord_m  # a bend or a turn on the spot shortens the chord
    i, d = i[moving], d[moving]
    a = np.arctan2(uv[i, 1], uv[i, 0]) - np.arctan2(d[:, 1], d[:, 0])
    out[i] = np.degrees(np.abs(np.angle(np.exp(1j * a))))
    return out


def blocked_share(spec: StoreSpec, xy: np.ndarray) -> float:
    """Share of plan points inside an obstacle of the plan (exact polygons, no margin) or off
    the plan (as the worker's grid counts them: a cart cannot be outside the store)."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    if len(xy) == 0:
        return float("nan")
    inside = (
        (xy[:, 0] < 0) | (xy[:, 1] < 0) | (xy[:, 0] > spec.width_m) | (xy[:, 1] > spec.height_m)
    )
    for ob in spec.obstacles:
        inside |= points_in_polygon(xy[:, 0], xy[:, 1], ob.polygon)
    return float(inside.mean())


@dataclass(frozen=True)
class Nudge:
    """The admin's direct correction of a placed piece on the plan: mirror (left-right, about the
    vertical line through the centre), then turn by ``rotate_deg`` (counter-clockwise, plan
    frame) about the centre, then shift by (dx, dy) metres. The centre is the piece's path
    centroid on the plan before the nudge."""

    dx: float = 0.0
    dy: float = 0.0
    rotate_deg: float = 0.0
    mirror: bool = False

    def matrix(self, centre: np.ndarray) -> np.ndarray:
        """The nudge as a 3x3 homogeneous plan -> plan transform."""
        th = math.radians(self.rotate_deg)
        c, s = math.cos(th), math.sin(th)
        A = np.array([[c, -s], [s, c]]) @ np.diag([-1.0 if self.mirror else 1.0, 1.0])
        centre = np.asarray(centre, np.float64)
        out = np.eye(3)
        out[:2, :2] = A
        out[:2, 2] = centre - A @ centre + np.array([self.dx, self.dy])
        return out


def placement_matrix(pl: dict[str, Any]) -> np.ndarray:
    """A stored placement (``R`` may hold a scale or a mirror, ``t``) as a 3x3 transform."""
    out = np.eye(3)
    out[:2, :2] = np.asarray(pl["R"], np.float64)
    out[:2, 2] = np.asarray(pl["t"], np.float64)
    return out


def nudge_placement(xy: np.ndarray, pl: dict[str, Any], nudge: Nudge) -> tuple[np.ndarray, ...]:
    """Compose a nudge with a placement: (R, t) of nudge o placement, about the path centroid."""
    M = placement_matrix(pl)
    placed = np.asarray(xy, np.float64) @ M[:2, :2].T + M[:2, 2]
    N = nudge.matrix(placed.mean(0)) @ M
    return N[:2, :2], N[:2, 2]


def points_residual(piece: Piece, R: np.ndarray, t: np.ndarray, points: list[Any]) -> float:
    """Mean distance (m) of the placed keyframes to the admin's (frame, x, y) points (NaN: none)."""
    idx = {int(f): i for i, f in enumerate(piece.frames)}
    use = [(idx[int(f)], x, y) for f, x, y in points if int(f) in idx]
    if not use:
        return float("nan")
    P = np.array([piece.xy[i] for i, _x, _y in use]) @ R.T + t
    Q = np.array([[x, y] for _i, x, y in use], np.float64)
    return float(np.mean(np.linalg.norm(P - Q, axis=1)))


def placement_json(p: Placement | None) -> dict[str, Any] | None:
    if p is None:
        return None

    def fin(x: float) -> float | None:
        return None if not math.isfinite(x) else round(float(x), 4)

    return {
        "R": [[float(v) for v in row] for row in p.R],
        "t": [float(v) for v in p.t],
        "method": p.method,
        "cost": fin(p.cost),
        "blocked_frac": fin(p.blocked_frac),
        "scan_m": fin(p.scan_m),
        "margin": fin(p.margin) if math.isfinite(p.margin) else ("inf" if p.margin > 0 else None),
        "residual_m": fin(p.residual_m),
    }


def piece_from_doc(d: dict[str, Any]) -> Piece:
    scale = d.get("scale")
    return Piece(
        d["run_id"],
        np.asarray(d["frames"], np.int64),
        np.asarray(d["xy"], np.float64),
        np.asarray(d["uv"], np.float64),
        float("nan") if scale is None else float(scale),
        dict(d.get("checks", {})),
    )


def set_points(
    doc: dict[str, Any],
    piece_id: str,
    pairs: list[tuple[int, float, float]],
    spec: StoreSpec | None = None,
    max_residual_m: float = POINTS_MAX_RESIDUAL_M,
) -> dict[str, Any]:
    """The admin's correction: keyframe -> plan point pairs place (or re-place) a piece.

    Points the piece's path fits worse than ``max_residual_m`` (mean) place nothing: their fit
    becomes the piece's candidate, marked ``misfit``, and the piece keeps its placement (or keeps
    waiting), so neither its labels nor the pieces chained from it stand on a path that does not
    match the store."""
    for d in doc["pieces"]:
        if d["id"] == piece_id:
            piece = piece_from_doc(d)
            pl = fit_points(piece, pairs)
            if spec is not None:
                pl.blocked_frac = blocked_share(spec, pl.apply(piece.xy, piece.uv)[0])
            out = placement_json(pl)
            assert out is not None
            out["points"] = [[int(f), float(x), float(y)] for f, x, y in pairs]
            if pl.residual_m > max_residual_m:
                d["candidate"] = {**out, "misfit": True, "max_residual_m": max_residual_m}
                return d
            if misfit(d):
                d["candidate"] = dict(out)
            d["placement"] = out
            d["status"] = "placed"
            return d
    raise KeyError(f"no piece {piece_id!r} in the placement")


def misfit(d: dict[str, Any]) -> bool:
    """Whether the admin's last points on this piece did not fit its path (``set_points``)."""
    return bool((d.get("candidate") or {}).get("misfit"))


def misfit_text(d: dict[str, Any]) -> str:
    """What the store page and the CLI say about points that did not fit a piece's path."""
    c = d.get("candidate") or {}
    return (
        f"the points do not fit piece {d['id']}'s path from the video (mean residual "
        f"{c.get('residual_m')} m, more than {c.get('max_residual_m')} m), so they place nothing: "
        "the path is likely wrong there (a bend or a depth scale that Structure from Motion got "
        "wrong). Check the points, drag the piece into place if it looks right, or re-record "
        "this stretch"
    )


def nudge_piece(
    doc: dict[str, Any], piece_id: str, nudge: Nudge, spec: StoreSpec | None = None
) -> dict[str, Any]:
    """The admin's drag / turn / mirror of a piece on the plan, composed with where it is now
    (its placement, else the worker's best candidate), scored like the admin's points are: the
    share of keyframes inside an obstacle of the plan (``blocked_share``) and the residual to the
    admin's points if it was placed by points. The worker's search scores (cost, depth against
    shelves, margin) belonged to the pose it found and are cleared here; the API scores the new
    pose again on the plan's grids (``backend.domain.planfit.rescore``)."""
    for d in doc["pieces"]:
        if d["id"] != piece_id:
            continue
        current = d.get("placement") or d.get("candidate")
        if current is None:
            raise ValueError(
                f"piece {piece_id!r} has no position on the plan yet (no depth scale): "
                "place it with two points first"
            )
        piece = piece_from_doc(d)
        R, t = nudge_placement(piece.xy, current, nudge)
        points = current.get("points") or []
        nan = float("nan")
        pl = Placement(R, t, "moved", nan, nan, nan, nan, points_residual(piece, R, t, points))
        if spec is not None:
            pl.blocked_frac = blocked_share(spec, pl.apply(piece.xy, piece.uv)[0])
        out = placement_json(pl)
        assert out is not None
        if points:
            out["points"] = points
        d["placement"] = out
        d["status"] = "placed"
        return d
    raise KeyError(f"no piece {piece_id!r} in the placement")
