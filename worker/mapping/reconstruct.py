"""Structure from Motion per segment of keyframes with pycolmap (SIFT, sequential matching,
incremental mapping), one sub-model at a time turned into plain arrays.

Mapping time is superlinear in the number of images, so a run is cut into segments of at most
``max_images`` keyframes and each is reconstructed on its own; pieces are joined on the floor plan.
"""

from __future__ import annotations

import itertools
import os
import shutil
import time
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


@dataclass(frozen=True)
class SfmSettings:
    """What the SfM of one segment spends its time on (``egocart bench sfm`` compares settings).

    ``max_features``: SIFT keypoints kept per image; ``first_octave`` -1 doubles the image first
    (COLMAP's default), 0 does not; ``overlap`` / ``quadratic``: each keyframe is matched with the
    next ``overlap`` ones, or, quadratic, with the 1st, 2nd, 4th, ... 2^(overlap-1)-th next ones
    instead (COLMAP 4.2.1's ``SequentialPairGenerator``: with 10 and segments of at most 150
    keyframes, 8 pairs per keyframe: +1, +2, +4, ... +128); ``ba_global_ratio``: a global
    bundle adjustment runs each time the registered images grow by this factor;
    ``ba_global_iterations`` / ``ba_local_iterations``: the iteration cap of each global / local
    bundle adjustment (-1: COLMAP's own); ``ba_global_refinements``: how many times a global
    bundle adjustment is run again after filtering outliers; ``upright``: SIFT without an
    orientation; ``watermark``: COLMAP's check of each pair for a fixed overlay;
    ``max_orientations``: descriptors per keypoint, one per dominant orientation (COLMAP: 2).

    The three global bundle adjustment settings are not COLMAP's (1.1, no cap, 5; ``COLMAP``
    below): chosen on 2026-12-20 with ``egocart bench sfm`` on the first 120 s of the egocart
    layout's tour ``train-00`` (validation), they cut the mapping stage to a quarter and the
    whole SfM of the clip to half, with more keyframes in checked pieces and no larger error
    (``worker/sweeps/sfm_settings.py``; docs/onboarding.md)."""

    max_features: int = 8192
    first_octave: int = -1
    overlap: int = 10
    quadratic: bool = True
    ba_global_ratio: float = 1.3
    ba_global_iterations: int = 10
    ba_global_refinements: int = 1
    ba_local_iterations: int = -1
    upright: bool = False
    watermark: bool = True
    max_orientations: int = 2


SFM = SfmSettings()
COLMAP = SfmSettings(ba_global_ratio=1.1, ba_global_iterations=-1, ba_global_refinements=5)
STAGES = ("features", "matching", "mapping")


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
    settings: SfmSettings = SFM,
    timings: dict[str, float] | None = None,
) -> list[SubModel]:
    """Reconstruct one segment; returns its sub-models of at least ``min_images`` keyframes.
    ``timings``, when given, gets the seconds of each of ``STAGES`` added to it."""
    import pycolmap

    clock = {k: 0.0 for k in STAGES} if timings is None else timings
    t0 = time.perf_counter()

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
    eo.sift.max_num_features = settings.max_features
    eo.sift.first_octave = settings.first_octave
    eo.sift.upright = settings.upright
    eo.sift.max_num_orientations = settings.max_orientations
    pycolmap.extract_features(
        db,
        imdir,
        camera_mode=pycolmap.CameraMode.SINGLE,
        reader_options=ro,
        extraction_options=eo,
        device=pycolmap.Device.cpu,
    )
    t1 = time.perf_counter()
    clock["features"] = clock.get("features", 0.0) + t1 - t0
    po = pycolmap.SequentialPairingOptions()
    po.overlap = settings.overlap
    po.quadratic_overlap = settings.quadratic
    po.loop_detection = False
    po.num_threads = threads
    mo = pycolmap.FeatureMatchingOptions()
    mo.num_threads = threads
    vo = pycolmap.TwoViewGeometryOptions()
    vo.detect_watermark = settings.watermark
    pycolmap.match_sequential(
        db,
        matching_options=mo,
        pairing_options=po,
        verification_options=vo,
        device=pycolmap.Device.cpu,
    )
    t2 = time.perf_counter()
    clock["matching"] = clock.get("matching", 0.0) + t2 - t1
    sp = work / "sparse"
    sp.mkdir()
    op = pycolmap.IncrementalPipelineOptions()
    op.num_threads = threads
    op.mapper.num_threads = threads
    op.random_seed = 0
    op.ba_refine_focal_length = False
    op.ba_refine_extra_params = False
    op.ba_global_frames_ratio = settings.ba_global_ratio
    op.ba_global_points_ratio = settings.ba_global_ratio
    op.ba_global_max_refinements = settings.ba_global_refinements
    if settings.ba_global_iterations > 0:
        op.ba_global_max_num_iterations = settings.ba_global_iterations
    if settings.ba_local_iterations > 0:
        op.ba_local_max_num_iterations = settings.ba_local_iterations
    recs = pycolmap.incremental_mapping(db, imdir, sp, options=op)
    clock["mapping"] = clock.get("mapping", 0.0) + time.perf_counter() - t2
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
