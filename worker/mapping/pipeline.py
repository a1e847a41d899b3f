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

from backend.domain.spec import StoreSpec
from worker.mapping.camera import Intrinsics
from worker.mapping.checks import Piece, check_and_cut
from worker.mapping.doc import load_doc, piece_from_doc, placement_json, set_points
from worker.mapping.keyframes import select_keyframes
from worker.mapping.placement import Placement, PlanGrids, accepted, scan_points, search
from worker.mapping.reconstruct import _read_depth, reconstruct, segments

Progress = Callable[[str, float], None]
ENTRANCE_RADIUS_M = 0.6
CHAIN_SPEED_MPS = 1.3  # walking pace and a little more
CHAIN_MAX_RADIUS_M = 10.0  # beyond this the whole floor is searched
# second look: a chained pose costing more than this is searched again this much wider. Chosen by
# worker/sweeps/chain_placement.py on the egocart layout's two mapping tours (validation): 2
# misplaced pieces -> 0, 93 -> 95 of 105 placed without clicks; 0.09-0.12 gave the same result
CHAIN_RECHECK_COST = 0.10
CHAIN_WIDE_M = 2.0
# a chained piece starts facing about where the previous one ended: SfM's first keyframes are
# loose by a few degrees, and the cart turns at most about 90 deg/s during a break
CHAIN_TURN_DEG = 25.0
CHAIN_TURN_DEG_S = 90.0
START_WINDOW_S = 6.0  # a first piece starting this soon after the video start is near the entrance


def depth_dir_for(video: Path) -> Path | None:
    d = video.with_name(f"{video.stem}_depth")
    return d if d.is_dir() else None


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
) -> dict[str, Any]:
    cam = cam or Intrinsics(height_m=spec.camera_height_m)
    grids = PlanGrids.for_spec(spec, cam.height_m)
    runs: list[dict[str, Any]] = []
    pieces_out: list[dict[str, Any]] = []
    unplaced: list[dict[str, Any]] = []
    n_total = len(videos)
    for vi, video in enumerate(videos):
        run_id = video.stem
        depth_dir = depth_dir_for(video)
        base = vi / n_total
        progress("keyframes", base)
        kf = select_keyframes(video, work / "keyframes" / run_id, run_id)
        c = cam.scaled_to(kf.width, kf.height) if kf.width != cam.width else cam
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
        for a, b, why in kf.bad_spans:
            unplaced.append(_span(run_id, a, b, fps, why))
        breaks = [
            k
            for k in range(1, len(kf.indices))
            if any(kf.indices[k - 1] < a <= kf.indices[k] for a, _b, _w in kf.bad_spans)
        ]
        segs = segments(kf.indices, breaks, max_segment)
        run_pieces: list[Piece] = []
        for si, seg in enumerate(segs):
            progress("reconstruct", base + (si + 0.5) / len(segs) / n_total)
            fr = [kf.indices[k] for k in seg]
            subs = reconstruct(
                [kf.images[k] for k in seg], fr, work / "sfm" / f"{run_id}_{si:02d}", c,
                depth_dir, threads=threads, log=log,
            )  # fmt: skip
            covered = np.zeros(len(fr), bool)
            for sub in subs:
                ps, dropped = check_and_cut(run_id, sub, fps)
                run_pieces += ps
                covered |= np.isin(np.asarray(fr), sub.frames)
                for a, b, why in dropped:
                    unplaced.append(_span(run_id, a, b, fps, why))
            # keyframes no sub-model kept: report their spans
            k = 0
            while k < len(fr):
                if covered[k]:
                    k += 1
                    continue
                j = k
                while j + 1 < len(fr) and not covered[j + 1]:
                    j += 1
                unplaced.append(_span(run_id, fr[k], fr[j] + 1, fps, "not reconstructed"))
                k = j + 1
        run_pieces.sort(key=lambda p: int(p.frames[0]))
        progress("place", base + 0.95 / n_total)
        depth_of = functools.partial(_read_depth, depth_dir)
        placed = place_run(spec, grids, run_pieces, depth_of, fps, c)
        for p, (pl, ok) in zip(run_pieces, placed, strict=True):
            pid = f"{run_id}.{len([q for q in pieces_out if q['run_id'] == run_id])}"
            pieces_out.append(
                {
                    "id": pid,
                    "run_id": run_id,
                    "frames": [int(f) for f in p.frames],
                    "span_s": [round(p.frames[0] / fps, 2), round(p.frames[-1] / fps, 2)],
                    "xy": np.round(p.xy, 4).tolist(),
                    "uv": np.round(p.uv, 5).tolist(),
                    "scale": None if not math.isfinite(p.scale) else round(p.scale, 5),
                    "checks": p.checks,
                    "candidate": placement_json(pl),
                    "placement": placement_json(pl) if ok else None,
                    "status": "placed" if ok else "needs points",
                }
            )
            if log:
                log(f"{pid}: {pieces_out[-1]['status']} {pieces_out[-1]['candidate']}")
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
    recheck_cost: float = CHAIN_RECHECK_COST,
    wide_m: float = CHAIN_WIDE_M,
) -> list[tuple[Placement | None, bool]]:
    """Place a run's pieces (in time order) on the plan: (best pose found, accepted) per piece.

    The first piece of a run that starts soon after the video start is searched near the entrance;
    a later one near where the last accepted piece was at its start (as far as a cart rolls in the
    gap, facing about the same way); one with neither, over the whole free floor."""
    out: list[tuple[Placement | None, bool]] = []
    prev: tuple[Piece, Placement] | None = None
    for p in pieces:
        depths = [depth_of(int(f)) for f in p.frames]
        pl: Placement | None = None
        if math.isfinite(p.scale):
            scan = scan_points(p.xy, p.uv, depths, cam)
            start_s = p.frames[0] / fps
            if prev is None and start_s <= START_WINDOW_S and spec.entrance is not None:
                # the trip starts at the entrance; the cart moved little before this piece
                r = min(4.0, ENTRANCE_RADIUS_M + 0.6 * start_s)
                pl = search(grids, p.xy, scan, spec.entrance, r, "entrance")
            elif prev is not None:
                pp, ppl = prev
                # where the previous piece was at this piece's start: its last keyframe, or,
                # where the two overlap (sub-models of one segment can share keyframes), its
                # keyframe at this piece's first frame
                k = min(int(np.searchsorted(pp.frames, p.frames[0])), len(pp.frames) - 1)
                ends, facings = ppl.apply(pp.xy[k : k + 1], pp.uv[k : k + 1])
                end, h_end = ends[0], facings[0]
                gap_s = max(0.0, (p.frames[0] - pp.frames[k]) / fps)
                # as far as a cart can roll in the gap: a tighter cap put the piece where it
                # could not be, and a look-alike spot inside the cap passed the checks
                r = 0.4 + CHAIN_SPEED_MPS * gap_s
                tol = min(np.pi, math.radians(CHAIN_TURN_DEG + CHAIN_TURN_DEG_S * gap_s))
                if r <= CHAIN_MAX_RADIUS_M:
                    anchor = (float(end[0]), float(end[1]))
                    facing = (math.atan2(h_end[1], h_end[0]), tol)
                    pl = search(grids, p.xy, scan, anchor, r, "chain", facing, p.uv[0])
                    if pl.cost > recheck_cost and wide_m > 0:
                        # a poor fit near the anchor: the previous piece's tail may have drifted
                        # (scale creeps down a long aisle). Look wider; take a clearly better pose
                        # there, and leave the piece to the admin when it is not clear.
                        wide = search(
                            grids, p.xy, scan, anchor, r + wide_m, "chain", facing, p.uv[0]
                        )
                        if wide.cost < pl.cost - 1e-6:  # a better pose further off
                            if not accepted(wide):  # ... but not a clear one
                                wide.margin = min(wide.margin, 0.0)
                            pl = wide
                else:
                    pl = search(grids, p.xy, scan, None, 0.0, "search")
            else:
                pl = search(grids, p.xy, scan, None, 0.0, "search")
        ok = pl is not None and accepted(pl)
        if ok:
            assert pl is not None
            prev = (p, pl)
        out.append((pl, ok))
    return out


def _span(run_id: str, a: int, b: int, fps: float, why: str) -> dict[str, Any]:
    return {
        "run_id": run_id,
        "frames": [int(a), int(b)],
        "start_s": round(a / fps, 2),
        "end_s": round(b / fps, 2),
        "reason": why,
    }


__all__ = ["depth_dir_for", "load_doc", "map_runs", "piece_from_doc", "place_run", "set_points"]
