"""Playback frames: the sampled frames, faces blurred, small JPEGs under data/frames/<session>/."""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import cv2

from worker.privacy.faces import blur_faces
from worker.video.decode import iter_sampled_frames

THUMB_WIDTH = 320


def write_session_frames(
    video: Path,
    out_dir: Path,
    *,
    sample_fps: float,
    progress: Callable[[float], None] | None = None,
    total: int | None = None,
) -> dict[str, int]:
    """Write blurred JPEG frames and an index; replaces a previous run's folder atomically."""
    tmp = out_dir.with_name(out_dir.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    index, faces = [], 0
    for n, (idx, t, frame) in enumerate(iter_sampled_frames(video, sample_fps), start=1):
        h, w = frame.shape[:2]
        if w > THUMB_WIDTH:
            frame = cv2.resize(
                frame, (THUMB_WIDTH, round(h * THUMB_WIDTH / w)), interpolation=cv2.INTER_AREA
            )
        blurred, k = blur_faces(frame)
        faces += k
        ok, buf = cv2.imencode(".jpg", blurred, [cv2.IMWRITE_JPEG_QUALITY, 80])
        if not ok:
            raise ValueError(f"could not encode frame {idx}")
        (tmp / f"{idx:07d}.jpg").write_bytes(buf.tobytes())
        index.append({"frame_index": idx, "t": round(t, 4), "faces_blurred": k})
        if progress and total and n % 10 == 0:
            progress(min(1.0, n / total))
    (tmp / "index.json").write_text(json.dumps(index))
    if out_dir.exists():
        shutil.rmtree(out_dir)
    os.replace(tmp, out_dir)
    return {"frames": len(index), "faces_blurred": faces}
