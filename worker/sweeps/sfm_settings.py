"""Sweep of the SfM settings of `egocart map` (``worker.mapping.reconstruct.SfmSettings``).

Validation only: the egocart layout's tour ``train-00`` (a store generated with
``egocart demo-store generate --out S --preset demo --seed 0 --no-test-splits``). The held-out
check of the chosen settings is the crosswise layout, mapped whole by ``egocart bench
onboarding`` (docs/onboarding.md).

Step 1, where the mapping stage's time goes (COLMAP's incremental mapper options on one segment
of 148 keyframes, the first 45 s, features and matches computed once; prints seconds and the
sub-models' sizes, no ground truth):

    python -m worker.sweeps.sfm_settings mapper --data S --frames 450

Step 2, the candidates against the product's settings on the first 120 s, side by side in one
process, with the pieces' error against the hidden ground truth (the runs of 2026-12-20, before
the product took ``ba_ref1``; ``--colmap`` now adds COLMAP's own settings as the old baseline):

    egocart bench sfm --data S --run train-00 --seconds 90 --try feat2k:max_features=2048 \\
        --try oct0:first_octave=0 --try ov6:overlap=6 --try ba13:ba_global_ratio=1.3
    egocart bench sfm --data S --run train-00 --seconds 120 \\
        --try ba:ba_global_ratio=1.3,ba_global_iterations=10 \\
        --try ba_kf:ba_global_ratio=1.3,ba_global_iterations=10,max_gap=6,min_flow_px=14 \\
        --try ba_r1:ba_global_ratio=1.3,ba_global_iterations=10,max_gap=5
    egocart bench sfm --data S --run train-00 --seconds 120 \\
        --try ba:ba_global_ratio=1.3,ba_global_iterations=10 \\
        --try ba_ref1:ba_global_ratio=1.3,ba_global_iterations=10,ba_global_refinements=1

Step 3 (2026-12-21), upright SIFT and COLMAP's watermark check, neither kept:

    egocart bench sfm --data S --run train-00 --seconds 120 --try upright:upright=true \
        --try nowm:watermark=false --try both:upright=true,watermark=false
    egocart bench sfm --data S --run train-00 --seconds 120 --try upright:upright=true --rounds 2

Step 4 (2026-12-21, later), matching without the quadratic neighbours (each keyframe with the next
10, instead of with the 1st, 2nd, 4th, ... 128th next: COLMAP's quadratic pairs replace the
linear ones, they do not add to them) and one descriptor per keypoint:

    egocart bench sfm --data S --run train-00 --seconds 120 --try noquad:quadratic=false \
        --try ori1:max_orientations=1 --json sfm-step4.json
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import click

MAPPER_VARIANTS: dict[str, dict[str, Any]] = {
    "colmap": {},
    "iterations 10": {"ba_global_max_num_iterations": 10},
    "ratio 1.3": {"ba_global_frames_ratio": 1.3, "ba_global_points_ratio": 1.3},
    "ratio 1.3, iterations 10": {
        "ba_global_frames_ratio": 1.3,
        "ba_global_points_ratio": 1.3,
        "ba_global_max_num_iterations": 10,
    },
    "ratio 1.3, iterations 5": {
        "ba_global_frames_ratio": 1.3,
        "ba_global_points_ratio": 1.3,
        "ba_global_max_num_iterations": 5,
    },
    "ratio 1.5, iterations 10": {
        "ba_global_frames_ratio": 1.5,
        "ba_global_points_ratio": 1.5,
        "ba_global_max_num_iterations": 10,
    },
    "ratio 1.3, iterations 10, 1 refinement": {
        "ba_global_frames_ratio": 1.3,
        "ba_global_points_ratio": 1.3,
        "ba_global_max_num_iterations": 10,
        "ba_global_max_refinements": 1,
    },
    "refinements 1 (global and local)": {
        "ba_global_max_refinements": 1,
        "ba_local_max_refinements": 1,
    },
    "20 initial trials": {"init_num_trials": 20},
}


@click.group()
def main() -> None:
    """SfM settings sweeps (validation store only)."""


@main.command("mapper")
@click.option(
    "--data", type=click.Path(path_type=Path, file_okay=False, exists=True), required=True
)
@click.option("--run", "run_id", default="train-00", show_default=True)
@click.option("--frames", default=450, show_default=True, help="The first this many video frames.")
def mapper(data: Path, run_id: str, frames: int) -> None:
    """Seconds of COLMAP's incremental mapping on one segment per option variant."""
    import pycolmap

    from worker.mapping.camera import Intrinsics
    from worker.mapping.keyframes import select_keyframes

    pycolmap.logging.minloglevel = 2
    cam = Intrinsics()
    with tempfile.TemporaryDirectory(prefix="egocart-sweep-sfm-") as tmp:
        w = Path(tmp)
        kf = select_keyframes(
            data / "mapping" / f"{run_id}.mp4", w / "kf", run_id, max_frames=frames
        )
        imdir = w / "images"
        imdir.mkdir()
        for p in kf.images:
            os.symlink(p.resolve(), imdir / p.name)
        db = w / "db.db"
        ro = pycolmap.ImageReaderOptions()
        ro.camera_model = "PINHOLE"
        ro.camera_params = f"{cam.f},{cam.f},{cam.cx},{cam.cy}"
        eo = pycolmap.FeatureExtractionOptions()
        eo.num_threads = 1
        t0 = time.perf_counter()
        pycolmap.extract_features(
            db, imdir, camera_mode=pycolmap.CameraMode.SINGLE, reader_options=ro,
            extraction_options=eo, device=pycolmap.Device.cpu,
        )  # fmt: skip
        po = pycolmap.SequentialPairingOptions()
        po.overlap, po.quadratic_overlap, po.loop_detection, po.num_threads = 10, True, False, 1
        mo = pycolmap.FeatureMatchingOptions()
        mo.num_threads = 1
        t1 = time.perf_counter()
        pycolmap.match_sequential(
            db, matching_options=mo, pairing_options=po,
            verification_options=pycolmap.TwoViewGeometryOptions(), device=pycolmap.Device.cpu,
        )  # fmt: skip
        click.echo(
            f"{len(kf.indices)} keyframes; features {t1 - t0:.1f} s, "
            f"matching {time.perf_counter() - t1:.1f} s"
        )
        for name, opts in MAPPER_VARIANTS.items():
            op = pycolmap.IncrementalPipelineOptions()
            op.num_threads = op.mapper.num_threads = 1
            op.random_seed = 0
            op.ba_refine_focal_length = op.ba_refine_extra_params = False
            for k, v in opts.items():
                setattr(op, k, v)
            sp = w / "sparse"
            shutil.rmtree(sp, ignore_errors=True)
            sp.mkdir()
            pycolmap.set_random_seed(0)
            t = time.perf_counter()
            recs = pycolmap.incremental_mapping(db, imdir, sp, options=op)
            sizes = sorted((r.num_reg_images() for r in recs.values()), reverse=True)
            click.echo(f"{name:<42} {time.perf_counter() - t:6.1f} s  sub-models {sizes}")


if __name__ == "__main__":
    main()
