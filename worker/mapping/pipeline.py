"""The `map` pipeline: mapping videos (+ depth) -> checked pieces -> placed on the floor plan.

Writes a placement document (JSON, see ``docs/onboarding.md``) that ``egocart map accept`` turns
into EgoCart-format labels. Nothing here reads a pose file.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from backend.domain.placement import true_runs
from backend.domain.planfit import (
    RULES,
    PlacementRules,
    judge_plan_fit,
    mark_chains,
    scan_json,
)
from backend.domain.spec import StoreSpec
from worker.mapping.camera import Intrinsics
from worker.mapping.checks import Piece, check_and_cut
from worker.mapping.doc import load_doc, piece_from_doc, placement_json, set_points
from worker.mapping.keyframes import KEYFRAMES, KeyframeRule, select_keyframes
from worker.mapping.placement import (
    Placement,
    PlanGrids,
    accepted,
    chain_search,
    scan_points,
    search,
)
from worker.mapping.reconstruct import SFM, SfmSettings, _read_depth, segments
from worker.mapping.segments import SegmentJob, SegmentPool

Progress = Callable[[str, float], None]
ENTRANCE_RADIUS_M = 0.6
START_WINDOW_S = 6.0  # a first piece starting this soon after the video start is near the entrance


def depth_dir_for(video: Path) -> Path | None:
    d = video.with_name(f"{video.stem}_depth")
    return d if d.is_dir() else None


def run_depth(
    run: dict[str, Any], cam: Intrinsics
) -> tuple[Intrinsics, Callable[[int], np.ndarray | None]]:
    """A mapped run's camera (``cam`` scaled to the run's frame size) and its depth frames by
    frame index (None where the video has no depth beside it), from the run's entry in the
    placement file."""
    w, h = int(run["width"]), int(run["height"])
    c = cam.scaled_to(w, h) if w != cam.width else cam
    return c, functools.partial(_read_depth, depth_dir_for(Path(run["video"])))


def piece_scan(
    p: Piece, depth_of: Callable[[int], np.ndarray | None], cam: Intrinsics
) -> np.ndarray:
    """Where the depth rays of a piece's keyframes end, in the piece's own frame (its *scan*)."""
    return scan_points(p.xy, p.uv, [depth_of(int(f)) for f in p.frames], cam)


def _noop(stage: str, frac: float) -> None:
    pass


def map_runs(
    spec: StoreSpec,
    videos: list[Path],
    work: Path,
    cam: Intrinsics | None = None,
    max_segment: int = 150,
    threads: int = 1,
    progress: Progress = _noop,
    log: Callable[[str], None] | None = None,
    sfm: SfmSettings = SFM,
    keyframes: KeyframeRule = KEYFRAMES,
) -> dict[str, Any]:
    """Map ``videos`` (one placement document for all of them). ``threads``: the cores this
    job may use; that many segments of a run are reconstructed at once, each in its own process
    on one thread (``worker.mapping.segments``), with the same result as one after the other."""
    cam = cam or Intrinsics(height_m=spec.camera_height_m)
    grids = PlanGrids.for_spec(spec, cam.height_m)
    with SegmentPool(threads) as pool:
        return _map_runs(spec, videos, work, cam, grids, max_segment, pool, progress, log, sfm,
                         keyframes)  # fmt: skip


def _map_runs(
    spec: StoreSpec,
    videos: list[Path],
    work: Path,
    cam: Intrinsics,
    grids: PlanGrids,
    max_segment: int,
    pool: SegmentPool,
    progress: Progress,
    log: Callable[[str], None] | None,
    sfm: SfmSettings,
    keyframes: KeyframeRule,
) -> dict[str, Any]:
    runs: list[dict[str, Any]] = []
    pieces_out: list[dict[str, Any]] = []
    unplaced: list[dict[str, Any]] = []
    n_total = len(videos)
    for vi, video in enumerate(videos):
        run_id = video.stem
        depth_dir = depth_dir_for(video)
        base = vi / n_total
        progress("keyframes", base)
        kf = select_keyframes(video, work / "keyframes" / run_id, run_id, keyframes)
        fps = kf.fps
        runs.append(
            {
                "run_id": run_id,
                "video": str(video),
                "fps": fps,
                "n_frames": kf.n_frames,
                "width": kf.width,
                "height": kf.height,
                "keyframes": len(kf.indices),
                "depth": depth_dir is not None,
            }
        )
        c, depth_of = run_depth(runs[-1], cam)
        for a, b, why in kf.bad_spans:
            unplaced.append(_span(run_id, a, b, fps, why))
        breaks = [
            k
            for k in range(1, len(kf.indices))
            if any(kf.indices[k - 1] < a <= kf.indices[k] for a, _b, _w in kf.bad_spans)
        ]
        segs = segments(kf.indices, breaks, max_segment)
        sfm_dir = work / "sfm"
        jobs = [
            SegmentJob(imgs, fr, sfm_dir / f"{run_id}_{si:02d}", c, depth_dir, sfm)
            for si, (imgs, fr) in enumerate(
                ([kf.images[k] for k in seg], [kf.indices[k] for k in seg]) for seg in segs
            )
        ]
        run_pieces: list[Piece] = []

        def seg_done(done: int, n: int, _base: float = base) -> None:
            progress("reconstruct", _base + done / max(1, n) / n_total)

        progress("reconstruct", base)
        for job, subs in zip(jobs, pool.run(jobs, log, seg_done), strict=True):
            fr = job.frames
            covered = np.zeros(len(fr), bool)
            for sub in subs:
                ps, dropped = check_and_cut(run_id, sub, fps)
                run_pieces += ps
                covered |= np.isin(np.asarray(fr), sub.frames)
                for a, b, why in dropped:
                    unplaced.append(_span(run_id, a, b, fps, why))
            # keyframes no sub-model kept: report their spans
            for k, j in true_runs(~covered):
                unplaced.append(_span(run_id, fr[k], fr[j] + 1, fps, "not reconstructed"))
        run_pieces.sort(key=lambda p: int(p.frames[0]))
        progress("place", base + 0.95 / n_total)
        scans: list[np.ndarray | None] = []
        placed = place_run(spec, grids, run_pieces, depth_of, fps, c, scans=scans)
        docs: list[dict[str, Any]] = []
        for p, (pl, ok), scan in zip(run_pieces, placed, scans, strict=True):
            docs.append(piece_doc(f"{run_id}.{len(docs)}", p, fps, pl, ok, scan))
        mark_chains(docs)
        judge_plan_fit(runs[-1], docs)
        pieces_out += docs
        if log:
            for d in docs:
                log(f"{d['id']}: {d['status']} {d['candidate']}")
    progress("done", 1.0)
    return {
        "version": 1,
        "store_id": spec.slug,
        "camera": {"width": cam.width, "height": cam.height, "hfov_deg": cam.hfov_deg},
        "runs": runs,
        "pieces": pieces_out,
        "unplaced_spans": unplaced,
    }


def place_run(
    spec: StoreSpec,
    grids: PlanGrids,
    pieces: list[Piece],
    depth_of: Callable[[int], np.ndarray | None],
    fps: float,
    cam: Intrinsics,
    scans: list[np.ndarray | None] | None = None,
    known_scans: list[np.ndarray | None] | None = None,
    rules: PlacementRules = RULES,
) -> list[tuple[Placement | None, bool]]:
    """Place a run's pieces (in time order) on the plan: (best pose found, accepted) per piece.

    The first piece of a run that starts soon after the video start is searched near the entrance;
    a later one near where the last accepted piece was at its start (as far as a cart rolls in the
    gap, facing about the same way: ``backend.domain.planfit.chain_search``); one with neither,
    over the whole free floor. Each piece's depth scan is appended to ``scans`` when given;
    ``known_scans`` gives them instead of the depth frames (a sweep placing the same pieces again)."""
    out: list[tuple[Placement | None, bool]] = []
    prev: tuple[Piece, Placement] | None = None
    for i, p in enumerate(pieces):
        pl: Placement | None = None
        scan: np.ndarray | None = None
        if math.isfinite(p.scale):
            known = known_scans[i] if known_scans is not None else None
            if known is None:
                known = piece_scan(p, depth_of, cam)
            scan = known
            start_s = p.frames[0] / fps
            if prev is None and start_s <= START_WINDOW_S and spec.entrance is not None:
                # the trip starts at the entrance; the cart moved little before this piece
                r = min(4.0, ENTRANCE_RADIUS_M + 0.6 * start_s)
                pl = search(grids, p.xy, known, spec.entrance, r, "entrance", alternatives=0)
            elif prev is not None:
                pl = chain_search(grids, prev, p, known, fps, rules)
            if pl is None:
                pl = search(grids, p.xy, known, None, 0.0, "search", None, None, rules.alternatives)
        if scans is not None:
            scans.append(scan)
        ok = pl is not None and accepted(pl, rules.min_margin)
        if ok:
            assert pl is not None
            if rules.anchors(pl.cost):
                prev = (p, pl)
        out.append((pl, ok))
    return out


def piece_doc(
    pid: str, p: Piece, fps: float, pl: Placement | None, ok: bool, scan: np.ndarray | None
) -> dict[str, Any]:
    """A piece as the placement file keeps it (see ``docs/onboarding.md``)."""
    return {
        "id": pid,
        "run_id": p.run_id,
        "frames": [int(f) for f in p.frames],
        "span_s": [round(p.frames[0] / fps, 2), round(p.frames[-1] / fps, 2)],
        "xy": np.round(p.xy, 4).tolist(),
        "uv": np.round(p.uv, 5).tolist(),
        "scale": None if not math.isfinite(p.scale) else round(p.scale, 5),
        "checks": p.checks,
        # where its depth rays end, in its own frame: the API scores an admin's correction with
        # it and chains the later pieces of the run from the admin's one
        "scan": None if scan is None else scan_json(scan),
        "candidate": placement_json(pl),
        "placement": placement_json(pl) if ok else None,
        "status": "placed" if ok else "needs points",
    }


def _span(run_id: str, a: int, b: int, fps: float, why: str) -> dict[str, Any]:
    return {
        "run_id": run_id,
        "frames": [int(a), int(b)],
        "start_s": round(a / fps, 2),
        "end_s": round(b / fps, 2),
        "reason": why,
    }


__all__ = [
    "depth_dir_for", "load_doc", "map_runs", "piece_doc", "piece_from_doc", "piece_scan",
    "place_run", "run_depth", "set_points",
]  # fmt: skip
