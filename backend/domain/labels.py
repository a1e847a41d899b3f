"""Which frames of a store's mapping videos the placed pieces label: one rule for the worker,
which writes the labels when the admin accepts, and the API, which says before the accept how
many labelled frames it would give and refuses an accept that could not train a model.

A pose for every video frame: within a piece, poses between keyframes are interpolated by frame
index (position linearly, heading along the shorter arc). Between two placed pieces of the same
run a gap of at most ``MAX_GAP_S`` (a stop or a turn on the spot, where SfM usually breaks) is
bridged the same way; longer gaps and unplaced pieces stay unlabelled. Keyframes where a piece's
path moves against its camera's heading are left out first (``trusted_keyframes``), and a piece
is split where SfM registered nothing for longer than ``MAX_GAP_S`` while the cart moved
(``labelling_stretches``), as if it were two pieces. Frames are then sampled at ``LABEL_FPS``
and those outside every zone of the store's zone map are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from backend.domain.placement import heading_vs_travel_deg, piece_from_doc, true_runs
from backend.domain.spec import StoreSpec
from backend.domain.zones import zone_of

MAX_GAP_S = 4.0
# inside a piece, keyframes more than MAX_GAP_S apart that are also this far apart on the floor
# are a break, not a stop (``labelling_stretches``)
MAX_GAP_MOVE_M = 0.5
# a keyframe whose path moves more than this away from where its camera looks labels nothing
# (``trusted_keyframes``)
MAX_BACKWARD_DEG = 90.0
# labels are sampled from the 10 fps mapping video at this rate (what `accept` writes)
LABEL_FPS = 3.0
# fewer labelled frames than this and training refuses (worker.train.trainer)
MIN_TRAIN_FRAMES = 20


def _run_frame_count(doc: dict[str, Any], run: dict[str, Any]) -> int:
    """Frames of a run's video: its ``n_frames``, or (a document without it) up to its last
    keyframe."""
    if run.get("n_frames") is not None:
        return int(run["n_frames"])
    last = [max(d["frames"]) for d in doc["pieces"] if d["run_id"] == run["run_id"] and d["frames"]]
    return int(max(last)) + 1 if last else 0


def trusted_keyframes(xy: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Which keyframes of a piece may label frames: not those where its path moves against the
    camera's heading (``backend.domain.placement.heading_vs_travel_deg`` over
    ``MAX_BACKWARD_DEG``). A cart rolls where its camera looks; SfM's path does not always: on
    `make demo`'s store the last keyframes of a 12 s piece went 1 m back down the aisle while the
    camera kept looking up it, and four labels from there taught the model that the aisle's end
    was a metre short, in the zone before it (a held-out session then lost 10 s to that zone).
    The keyframes at either end, where the path's direction is not known, go with the nearest
    keyframe where it is. Frames between the keyframes left are interpolated as within a piece."""
    off = heading_vs_travel_deg(xy, uv)
    bad = off > MAX_BACKWARD_DEG  # NaN (not moving) is not
    known = np.flatnonzero(np.isfinite(off))
    if len(known):
        bad[: known[0]] = bad[known[0]]
        bad[known[-1] + 1 :] = bad[known[-1]]
    return ~bad


def _trusted_or_none(xy: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """``trusted_keyframes``, or none when fewer than 2 are left (nothing to interpolate)."""
    keep = trusted_keyframes(xy, uv)
    return keep if keep.sum() >= 2 else np.zeros_like(keep)


def labelling_stretches(
    frames: np.ndarray, xy: np.ndarray, uv: np.ndarray, fps: float
) -> list[np.ndarray]:
    """The keyframes of a placed piece that label frames, as index arrays, each stretch
    interpolated on its own: its ``trusted_keyframes`` (none when fewer than 2 are left), split
    where SfM registered no keyframe for more than ``MAX_GAP_S`` while the path moved more than
    ``MAX_GAP_MOVE_M`` (``keyframe_breaks``); a stretch of one keyframe labels nothing.

    Such a break is a gap between pieces in all but name, so it is treated like one longer than
    ``MAX_GAP_S``: not bridged. On the seed-15 layout (validation) the one such break of 408
    pieces was a tour's last keyframe, registered 6 s after the one before and 8.9 m from it
    (the cart went 2.7 m round a corner): it and the 6 s interpolated towards it were up to
    8.3 m off. Stops (the path still, keyframes 4-10 s apart on the trips) are no break."""
    idx = np.flatnonzero(_trusted_or_none(xy, uv))
    cut = keyframe_breaks(frames[idx], xy[idx], fps)
    return [part for part in np.split(idx, cut + 1) if len(part) >= 2]


def keyframe_breaks(frames: np.ndarray, xy: np.ndarray, fps: float) -> np.ndarray:
    """Positions k where keyframes k and k + 1 are more than ``MAX_GAP_S`` apart in time and
    more than ``MAX_GAP_MOVE_M`` apart on the floor (SfM registered nothing while the cart
    moved)."""
    if len(frames) < 2:
        return np.zeros(0, np.int64)
    dt = np.diff(np.asarray(frames, np.float64)) / fps
    moved = np.linalg.norm(np.diff(np.asarray(xy, np.float64), axis=0), axis=1)
    return np.flatnonzero((dt > MAX_GAP_S) & (moved > MAX_GAP_MOVE_M))


UNTRUSTED_REASON = "placed, but its path moves against the camera's heading: labels nothing"
BREAK_REASON = "placed, but SfM registered nothing here while the cart moved: labels nothing"


def untrusted_spans(doc: dict[str, Any]) -> list[dict[str, Any]]:
    """The video time spans of placed pieces that label nothing: each run of keyframes that
    ``trusted_keyframes`` drops (a whole piece when fewer than 2 are left), and each
    ``keyframe_breaks`` gap with a lone keyframe beyond it, so the store page can say which
    stretches an accept leaves out and why (re-recording them helps; moving the piece does
    not). Frames of a dropped run may still be bridged from the pieces on either side."""
    fps = {r["run_id"]: float(r["fps"]) for r in doc["runs"]}
    out: list[dict[str, Any]] = []
    for d in doc["pieces"]:
        if d.get("placement") is None or d["run_id"] not in fps:
            continue
        p, r = piece_from_doc(d), fps[d["run_id"]]
        trusted = _trusted_or_none(p.xy, p.uv)
        spans = [(k, j, UNTRUSTED_REASON) for k, j in true_runs(~trusted)]
        idx = np.flatnonzero(trusted)
        for c in keyframe_breaks(p.frames[idx], p.xy[idx], r):
            spans.append((int(idx[c]), int(idx[c + 1]), BREAK_REASON))
        for k, j, why in sorted(spans):
            a, b = int(p.frames[k]), int(p.frames[j]) + 1
            out.append(
                {"run_id": d["run_id"], "piece": d["id"], "frames": [a, b],
                 "start_s": round(a / r, 2), "end_s": round(b / r, 2), "reason": why}
            )  # fmt: skip
    return out


def frame_poses(doc: dict[str, Any], run_id: str) -> dict[str, np.ndarray]:
    """x, y, u, v and `valid` for every video frame of one run."""
    run = next(r for r in doc["runs"] if r["run_id"] == run_id)
    n, fps = _run_frame_count(doc, run), float(run["fps"])
    kf_f: list[np.ndarray] = []
    kf_xy: list[np.ndarray] = []
    kf_th: list[np.ndarray] = []
    for d in doc["pieces"]:
        if d["run_id"] != run_id or d.get("placement") is None:
            continue
        p = piece_from_doc(d)
        R, t = np.asarray(d["placement"]["R"]), np.asarray(d["placement"]["t"])
        for keep in labelling_stretches(p.frames, p.xy, p.uv, fps):
            xy = p.xy[keep] @ R.T + t
            uv = p.uv[keep] @ R.T
            kf_f.append(p.frames[keep])
            kf_xy.append(xy)
            kf_th.append(np.unwrap(np.arctan2(uv[:, 1], uv[:, 0])))
    out = {k: np.full(n, np.nan) for k in ("x", "y", "u", "v")}
    valid = np.zeros(n, bool)
    if not kf_f:
        return {**out, "valid": valid}
    order = np.argsort([f[0] for f in kf_f])
    F = [kf_f[i] for i in order]
    XY = [kf_xy[i] for i in order]
    TH = [kf_th[i] for i in order]
    # join pieces with short gaps into chains, then interpolate each chain
    chains: list[tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]] = []
    for f, xy, th in zip(F, XY, TH, strict=True):
        if chains and (f[0] - chains[-1][0][-1][-1]) / fps <= MAX_GAP_S:
            last_th = chains[-1][2][-1][-1]
            th = th + 2 * np.pi * np.round((last_th - th[0]) / (2 * np.pi))
            chains[-1][0].append(f)
            chains[-1][1].append(xy)
            chains[-1][2].append(th)
        else:
            chains.append(([f], [xy], [th]))
    for fs, xys, ths in chains:
        f = np.concatenate(fs)
        xy = np.concatenate(xys)
        th = np.concatenate(ths)
        keep = np.r_[True, np.diff(f) > 0]
        f, xy, th = f[keep], xy[keep], th[keep]
        idx = np.arange(f[0], min(f[-1] + 1, n))
        out["x"][idx] = np.interp(idx, f, xy[:, 0])
        out["y"][idx] = np.interp(idx, f, xy[:, 1])
        a = np.interp(idx, f, th)
        out["u"][idx], out["v"][idx] = np.cos(a), np.sin(a)
        valid[idx] = True
    return {**out, "valid": valid}


def label_step(run: dict[str, Any], sample_fps: float = LABEL_FPS) -> int:
    """Every how many video frames of a run one is labelled."""
    return max(1, round(float(run["fps"]) / sample_fps))


def sampled_labels(
    doc: dict[str, Any], run_id: str, spec: StoreSpec, sample_fps: float = LABEL_FPS
) -> tuple[dict[str, np.ndarray], list[int], list[int]]:
    """(every frame's pose, the labelled frames, their zones): the frames sampled at
    ``sample_fps`` that have a pose and lie in a zone of ``spec``."""
    run = next(r for r in doc["runs"] if r["run_id"] == run_id)
    poses = frame_poses(doc, run_id)
    pick = np.arange(0, len(poses["valid"]), label_step(run, sample_fps))
    pick = pick[poses["valid"][pick]]
    if not len(pick):
        return poses, [], []
    zones = zone_of(spec, poses["x"][pick], poses["y"][pick])
    inside = zones >= 0
    return poses, pick[inside].tolist(), zones[inside].tolist()


@dataclass
class LabelTally:
    """What an accept of a placement would label now: frames per run, and the zones they lie in."""

    frames: dict[str, int] = field(default_factory=dict)
    zones: set[int] = field(default_factory=set)

    def add(self, other: LabelTally) -> None:
        self.frames.update(other.frames)
        self.zones |= other.zones

    def total(self) -> int:
        return sum(self.frames.values())

    def zones_missing(self, spec: StoreSpec) -> list[str]:
        """Names of the store's zones with no labelled frame (a mapping video should pass them)."""
        return [z.name for z in spec.zones if z.id not in self.zones]


def tally_labels(doc: dict[str, Any], spec: StoreSpec, sample_fps: float = LABEL_FPS) -> LabelTally:
    out = LabelTally()
    for r in doc["runs"]:
        _poses, pick, zones = sampled_labels(doc, r["run_id"], spec, sample_fps)
        out.frames[r["run_id"]] = len(pick)
        out.zones.update(zones)
    return out
