"""Structure from Motion per segment of keyframes with pycolmap (SIFT, sequential matching,
incremental mapping), one sub-model at a time turned into plain arrays.

Mapping time is superlinear in the number of images, so a run is cut into segments of at most
``max_images`` keyframes and each is reconstructed on its own; pieces are joined on the floor plan.
"""

from __future__ import annotations

import itertools
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from worker.mapping.camera import Intrinsics


@dataclass
class SubModel:
    """One reconstructed sub-model: keyframes in time order with their SfM poses."""

    frames: np.ndarray  # (N,) video frame indices
    centres: np.ndarray  # (N, 3) camera centres, SfM units
    rotations: np.ndarray  # (N, 3, 3) cam_from_world rotations
    depth_ratio: np.ndarray  # (N,) median depth-channel / SfM depth per keyframe (nan: none)
    depth_obs: np.ndarray  # (N,) observations behind each ratio
    reproj_px: float

    @property
    def forward(self) -> np.ndarray:  # optical axis in world
        return np.einsum("nij,i->nj", self.rotations, np.array([0.0, 0.0, 1.0]))

    @property
    def up(self) -> np.ndarray:  # camera up (COLMAP y points down)
        return np.einsum("nij,i->nj", self.rotations, np.array([0.0, -1.0, 0.0]))

    def subset(self, keep: np.ndarray) -> SubModel:
        return SubModel(
            self.frames[keep],
            self.centres[keep],
            self.rotations[keep],
            self.depth_ratio[keep],
            self.depth_obs[keep],
            self.reproj_px,
        )


def segments(indices: list[int], breaks: list[int], max_images: int) -> list[list[int]]:
    """Cut keyframe positions 0..n-1 at ``breaks`` (positions) and every ``max_images``."""
    out: list[list[int]] = []
    bounds = [0, *sorted(b for b in set(breaks) if 0 < b < len(indices)), len(indices)]
    for a, b in itertools.pairwise(bounds):
        n = -(-(b - a) // max_images)  # equal parts, none tiny
        edges = np.linspace(a, b, n + 1).round().astype(int)
        out += [list(range(e0, e1)) for e0, e1 in itertools.pairwise(edges)]
    return out


def _read_depth(depth_dir: Path | None, frame: int) -> np.ndarray | None:
    if depth_dir is None:
        return None
    p = depth_dir / f"{frame:06d}.png"
    if not p.exists():
        return None
    import cv2

    d = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    return None if d is None else d.astype(np.float32) / 1000.0


def reconstruct(
    images: list[Path],
    frames: list[int],
    work: Path,
    cam: Intrinsics,
    depth_dir: Path | None = None,
    threads: int = 1,
    min_images: int = 8,
    log: Callable[[str], None] | None = None,
) -> list[SubModel]:
    """Reconstruct one segment; returns its sub-models of at least ``min_images`` keyframes."""
    import pycolmap

    pycolmap.logging.minloglevel = 2  # errors only: INFO lines per image swamp the job log
    shutil.rmtree(work, ignore_errors=True)
    imdir = work / "images"
    imdir.mkdir(parents=True)
    by_name: dict[str, int] = {}
    for p, f in zip(images, frames, strict=True):
        os.symlink(p.resolve(), imdir / p.name)
        by_name[p.name] = f
    db = work / "db.db"
    pycolmap.set_random_seed(0)
    ro = pycolmap.ImageReaderOptions()
    ro.camera_model = "PINHOLE"
    ro.camera_params = f"{cam.f},{cam.f},{cam.cx},{cam.cy}"
    eo = pycolmap.FeatureExtractionOptions()
    eo.num_threads = threads
    eo.sift.max_num_features = 8192
    pycolmap.extract_features(
        db,
        imdir,
        camera_mode=pycolmap.CameraMode.SINGLE,
        reader_options=ro,
        extraction_options=eo,
        device=pycolmap.Device.cpu,
    )
    po = pycolmap.SequentialPairingOptions()
    po.overlap = 10
    po.quadratic_overlap = True
    po.loop_detection = False
    po.num_threads = threads
    mo = pycolmap.FeatureMatchingOptions()
    mo.num_threads = threads
    pycolmap.match_sequential(
        db,
        matching_options=mo,
        pairing_options=po,
        verification_options=pycolmap.TwoViewGeometryOptions(),
        device=pycolmap.Device.cpu,
    )
    sp = work / "sparse"
    sp.mkdir()
    op = pycolmap.IncrementalPipelineOptions()
    op.num_threads = threads
    op.mapper.num_threads = threads
    op.random_seed = 0
    op.ba_refine_focal_length = False
    op.ba_refine_extra_params = False
    recs = pycolmap.incremental_mapping(db, imdir, sp, options=op)
    out = []
    for rec in recs.values():
        if rec.num_reg_images() < min_images:
            continue
        out.append(to_submodel(rec, by_name, depth_dir))
        if log:
            log(
                f"sub-model {out[-1].frames[0]}-{out[-1].frames[-1]}: {len(out[-1].frames)} keyframes"
            )
    return out


def to_submodel(rec, by_name: dict[str, int], depth_dir: Path | None) -> SubModel:  # type: ignore[no-untyped-def]
    """A pycolmap Reconstruction as arrays, with the depth-channel / SfM depth ratio per image."""
    rows = []
    for img in rec.images.values():
        if not img.has_pose:
            continue
        T = img.cam_from_world()
        R = np.asarray(T.rotation.matrix())
        t = np.asarray(T.translation).ravel()
        dm = _read_depth(depth_dir, by_name[img.name])
        ratio, nobs = float("nan"), 0
        if dm is not None:
            rs = []
            for p2 in img.get_observation_points2D():
                X = np.asarray(rec.points3D[p2.point3D_id].xyz)
                z = float((R @ X + t)[2])
                u, v = int(p2.xy[0]), int(p2.xy[1])
                if z > 0 and 0 <= u < dm.shape[1] and 0 <= v < dm.shape[0] and dm[v, u] > 0.2:
                    rs.append(dm[v, u] / z)
            if len(rs) >= 10:
                ratio, nobs = float(np.median(rs)), len(rs)
        C = np.asarray(img.projection_center()).ravel()
        rows.append((by_name[img.name], C, R, ratio, nobs))
    rows.sort(key=lambda r: r[0])
    return SubModel(
        np.array([r[0] for r in rows], np.int64),
        np.array([r[1] for r in rows]).reshape(-1, 3),
        np.array([r[2] for r in rows]).reshape(-1, 3, 3),
        np.array([r[3] for r in rows]),
        np.array([r[4] for r in rows], np.int64),
        float(rec.compute_mean_reprojection_error()),
    )
