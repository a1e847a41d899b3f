"""Training and test frames with known poses: EgoCart-format folders and video + poses CSV."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from worker.localize.errors import LocalizationError

# At 3 fps a cart moves well under this between frames; a longer step starts a new run.
RUN_BREAK_M = 2.5


@dataclass
class FrameSet:
    """Frames (image files or decoded images) with 3-DOF poses, zone labels and run ids."""

    xy: np.ndarray  # [N, 2] metres
    uv: np.ndarray  # [N, 2] unit heading
    zone: np.ndarray  # [N] int
    run: np.ndarray  # [N] int, frames of one continuous 3 fps run share an id, in order
    paths: list[Path] = field(default_factory=list)
    images: list[np.ndarray] | None = None  # BGR, when frames come from a video
    t: np.ndarray | None = None  # seconds within the run, when known

    def step_seconds(self, default: float = 1 / 3) -> float:
        """Typical time between consecutive frames of a run."""
        if self.t is None or len(self.t) < 2:
            return default
        d = np.diff(self.t)[np.diff(self.run) == 0]
        d = d[d > 0]
        return float(np.median(d)) if len(d) else default

    def __len__(self) -> int:
        return len(self.xy)

    def image(self, i: int) -> np.ndarray:
        if self.images is not None:
            return self.images[i]
        img = cv2.imread(str(self.paths[i]), cv2.IMREAD_COLOR)
        if img is None:
            raise LocalizationError(f"cannot read image {self.paths[i]}")
        return img

    def subset(self, idx: np.ndarray) -> FrameSet:
        idx = np.asarray(idx)
        return FrameSet(
            xy=self.xy[idx],
            uv=self.uv[idx],
            zone=self.zone[idx],
            run=self.run[idx],
            paths=[self.paths[i] for i in idx] if self.paths else [],
            images=[self.images[i] for i in idx] if self.images is not None else None,
            t=self.t[idx] if self.t is not None else None,
        )


def infer_runs(xy: np.ndarray) -> np.ndarray:
    """Run ids from pose continuity (EgoCart's own txt files list frames run by run)."""
    if len(xy) == 0:
        return np.zeros(0, np.int64)
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    return np.concatenate([[0], np.cumsum(step > RUN_BREAK_M)]).astype(np.int64)


def _read_frames_parquet(txt: Path, n: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Run ids and times from the demo store's `frames.parquet` beside the split file, if present."""
    f = txt.parent / "frames.parquet"
    if not f.exists():
        return None
    import pyarrow.parquet as pq

    tab = pq.read_table(f, columns=["line", "run_id", "t"]).to_pandas()
    if len(tab) != n:
        return None
    tab = tab.sort_values("line")
    # run_id may be a name ("train-00"); number the runs in order of appearance.
    _, first, inv = np.unique(
        tab["run_id"].astype(str).to_numpy(), return_index=True, return_inverse=True
    )
    rank = np.argsort(np.argsort(first))
    return rank[inv].astype(np.int64), tab["t"].to_numpy(np.float64)


def load_egocart_split(txt: Path, n_zones: int | None = None) -> FrameSet:
    """Read an EgoCart split file: `rgb/x.jpg depth/x.png x y u v class` per line."""
    txt = Path(txt)
    if not txt.exists():
        raise LocalizationError(f"split file not found: {txt}")
    paths, rows = [], []
    for ln, line in enumerate(txt.read_text().splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) < 7:
            raise LocalizationError(f"{txt}:{ln}: expected 7 columns (rgb depth x y u v class)")
        paths.append(txt.parent / parts[0])
        rows.append([float(v) for v in parts[2:7]])
    if not rows:
        raise LocalizationError(f"{txt} lists no frames")
    a = np.asarray(rows, np.float64)
    uv = a[:, 2:4] / np.maximum(np.linalg.norm(a[:, 2:4], axis=1, keepdims=True), 1e-9)
    zone = a[:, 4].astype(np.int64)
    # The published EgoCart labels count classes from 1; store zones count from 0.
    if n_zones is not None and zone.min() >= 1 and zone.max() == n_zones:
        zone = zone - 1
    meta = _read_frames_parquet(txt, len(a))
    if meta is None:
        # EgoCart's own files list frames run by run at 3 fps.
        runs, t = infer_runs(a[:, :2]), None
    else:
        runs, t = meta
    return FrameSet(xy=a[:, :2], uv=uv, zone=zone, run=runs, paths=paths, t=t)


def find_split(data: Path, name: str) -> Path:
    """`DIR/<name>/<name>.txt` (EgoCart layout) or `DIR/<name>.txt`."""
    for cand in (data / name / f"{name}.txt", data / f"{name}.txt"):
        if cand.exists():
            return cand
    raise LocalizationError(
        f"no {name}.txt under {data} (expected {data / name / (name + '.txt')})"
    )


def load_video_poses(video: Path, poses_csv: Path, sample_fps: float, zone_of=None) -> FrameSet:  # type: ignore[no-untyped-def]
    """A mapping video plus a CSV of poses (frame_index or t, x, y, u or heading_deg, v, zone_id)."""
    from worker.localize.video import decode_sampled

    with open(poses_csv, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise LocalizationError(f"{poses_csv} has no rows")
    cols = set(rows[0])
    if not {"x", "y"} <= cols or not ({"u", "v"} <= cols or "heading_deg" in cols):
        raise LocalizationError(f"{poses_csv}: need columns x, y and u, v (or heading_deg)")
    if "frame_index" not in cols and "t" not in cols:
        raise LocalizationError(f"{poses_csv}: need a frame_index or t column")
    xy = np.array([[float(r["x"]), float(r["y"])] for r in rows])
    if {"u", "v"} <= cols:
        uv = np.array([[float(r["u"]), float(r["v"])] for r in rows])
    else:
        a = np.radians([float(r["heading_deg"]) for r in rows])
        uv = np.stack([np.cos(a), np.sin(a)], 1)
    uv /= np.maximum(np.linalg.norm(uv, axis=1, keepdims=True), 1e-9)
    decoded = decode_sampled(Path(video), sample_fps)
    if "frame_index" in cols:
        key = np.array([int(float(r["frame_index"])) for r in rows])
        order = {int(k): i for i, k in enumerate(key)}
        pick = [order.get(int(f)) for f in decoded.frame_index]
    else:
        tt = np.array([float(r["t"]) for r in rows])
        pick = [int(np.argmin(np.abs(tt - t))) for t in decoded.t]
    keep = [i for i, p in enumerate(pick) if p is not None]
    if not keep:
        raise LocalizationError(f"no decoded frame of {video} has a pose in {poses_csv}")
    rows_i = np.array([pick[i] for i in keep], np.int64)
    if "zone_id" in cols:
        zone = np.array([int(float(rows[i]["zone_id"])) for i in rows_i])
    elif zone_of is not None:
        zone = np.asarray(zone_of(xy[rows_i]), np.int64)
    else:
        raise LocalizationError(f"{poses_csv}: no zone_id column and no store to derive zones from")
    images = [decoded.frames[i] for i in keep]
    return FrameSet(
        xy=xy[rows_i],
        uv=uv[rows_i],
        zone=zone,
        run=np.zeros(len(rows_i), np.int64),
        images=images,
        t=decoded.t[keep],
    )
