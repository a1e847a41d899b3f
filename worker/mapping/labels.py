"""Labels from a placement: a pose for every sampled video frame, written as an EgoCart split.

Which frames get which pose and zone is ``backend.domain.labels`` (the API counts them with the
same rule before an accept); this module decodes those frames and writes them. Unplaced stretches
stay unlabelled and are reported.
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

from backend.domain.labels import LABEL_FPS, frame_poses, label_step, sampled_labels
from backend.domain.spec import StoreSpec
from worker.mapping.pipeline import depth_dir_for

__all__ = ["frame_poses", "write_labels"]


def write_labels(
    doc: dict[str, Any],
    spec: StoreSpec,
    out: Path,
    sample_fps: float = LABEL_FPS,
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
        poses, pick, zones = sampled_labels(doc, run["run_id"], spec, sample_fps)
        fps = float(run["fps"])
        step = label_step(run, sample_fps)
        video = Path(run["video"])
        ddir = depth_dir_for(video)
        cap = cv2.VideoCapture(str(video))
        zone_at = dict(zip(pick, [int(z) for z in zones], strict=True))
        i = -1
        while pick:
            ok, frame = cap.read()
            if not ok:
                break
            i += 1
            if i > pick[-1]:
                break
            if i not in zone_at:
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
                "frames": len(poses["valid"]),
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
