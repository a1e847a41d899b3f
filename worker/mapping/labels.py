"""Labels from a placement: a pose for every sampled video frame, written as an EgoCart split.

Within a piece, poses between keyframes are interpolated by frame index (position linearly,
heading along the shorter arc). Between two placed pieces of the same run a gap of at most
``MAX_GAP_S`` (a stop or a turn on the spot, where SfM usually breaks) is bridged the same way;
longer gaps and unplaced pieces stay unlabelled and are reported. Zones come from the store's
zone map.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from backend.domain.spec import StoreSpec
from worker.mapping.doc import piece_from_doc
from worker.mapping.pipeline import depth_dir_for
from worker.sim import geometry

MAX_GAP_S = 4.0


def frame_poses(doc: dict[str, Any], run_id: str) -> dict[str, np.ndarray]:
    """x, y, u, v and `valid` for every video frame of one run."""
    run = next(r for r in doc["runs"] if r["run_id"] == run_id)
    n, fps = int(run["n_frames"]), float(run["fps"])
    kf_f: list[np.ndarray] = []
    kf_xy: list[np.ndarray] = []
    kf_th: list[np.ndarray] = []
    for d in doc["pieces"]:
        if d["run_id"] != run_id or d.get("placement") is None:
            continue
        p = piece_from_doc(d)
        R, t = np.asarray(d["placement"]["R"]), np.asarray(d["placement"]["t"])
        xy = p.xy @ R.T + t
        uv = p.uv @ R.T
        kf_f.append(p.frames)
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
        idx = np.arange(f[0], f[-1] + 1)
        out["x"][idx] = np.interp(idx, f, xy[:, 0])
        out["y"][idx] = np.interp(idx, f, xy[:, 1])
        a = np.interp(idx, f, th)
        out["u"][idx], out["v"][idx] = np.cos(a), np.sin(a)
        valid[idx] = True
    return {**out, "valid": valid}


def write_labels(
    doc: dict[str, Any],
    spec: StoreSpec,
    out: Path,
    sample_fps: float = 3.0,
    progress: Callable[[str, float], None] | None = None,
) -> dict[str, Any]:
    """Write ``out/train_set/{train_set.txt, rgb/, depth/, frames.parquet}`` and a summary."""
    split = out / "train_set"
    if split.exists():
        shutil.rmtree(split)
    (split / "rgb").mkdir(parents=True)
    (split / "depth").mkdir()
    lines: list[str] = []
    rows: list[dict[str, Any]] = []
    summary_runs = []
    for ri, run in enumerate(doc["runs"]):
        poses = frame_poses(doc, run["run_id"])
        fps = float(run["fps"])
        n = int(run["n_frames"])
        step = max(1, round(fps / sample_fps))
        pick = [i for i in range(0, n, step) if poses["valid"][i]]
        zones: list[int] = (
            geometry.zone_of(spec, poses["x"][pick], poses["y"][pick]).tolist() if pick else []
        )
        video = Path(run["video"])
        ddir = depth_dir_for(video)
        cap = cv2.VideoCapture(str(video))
        want = set(pick)
        zone_at = dict(zip(pick, [int(z) for z in zones], strict=True))
        i = -1
        while pick:
            ok, frame = cap.read()
            if not ok:
                break
            i += 1
            if i > pick[-1]:
                break
            if i not in want or zone_at[i] < 0:
                continue
            k = len(lines)
            rgb, dep = f"rgb/{k:06d}.jpg", f"depth/{k:06d}.png"
            cv2.imwrite(str(split / rgb), frame, [cv2.IMWRITE_JPEG_QUALITY, 92])
            src = ddir / f"{i:06d}.png" if ddir is not None else None
            if src is not None and src.exists():
                shutil.copyfile(src, split / dep)
            else:
                cv2.imwrite(str(split / dep), np.zeros(frame.shape[:2], np.uint16))
            x, y, u, v = (float(poses[c][i]) for c in ("x", "y", "u", "v"))
            lines.append(f"{rgb} {dep} {x:.6f} {y:.6f} {u:.9f} {v:.9f} {zone_at[i]}")
            rows.append(
                {
                    "line": k,
                    "rgb": rgb,
                    "depth": dep,
                    "run_id": run["run_id"],
                    "frame_in_run": i,
                    "t": i / fps,
                    "fps": fps / step,
                    "x": x,
                    "y": y,
                    "u": u,
                    "v": v,
                    "zone_id": zone_at[i],
                    "source": "sfm",
                }
            )
        cap.release()
        summary_runs.append(
            {
                "run_id": run["run_id"],
                "frames": n,
                "labelled_frac": round(float(poses["valid"].mean()), 4),
                "written": sum(1 for r in rows if r["run_id"] == run["run_id"]),
            }
        )
        if progress:
            progress("labels", (ri + 1) / len(doc["runs"]))
    if not lines:
        raise ValueError("no piece is placed yet: place pieces (or give points) before accepting")
    (split / "train_set.txt").write_text("\n".join(lines) + "\n")
    pq.write_table(pa.Table.from_pylist(rows), split / "frames.parquet", compression="zstd")
    seen = {int(r["zone_id"]) for r in rows}
    missing = [z.name for z in spec.zones if z.id not in seen]
    return {"frames": len(lines), "runs": summary_runs, "zones_missing": missing}
