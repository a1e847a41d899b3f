"""Synthetic mapping runs for the tests and `egocart bench onboarding` (issue 13's input format).

``DIR/mapping/<run_id>.mp4`` (mp4v, 10 fps) plus ``DIR/mapping/<run_id>_depth/NNNNNN.png`` (16-bit
millimetres, one per video frame). The ground-truth poses go to a separate file the product never
sees (``gt_dir/<run_id>.npz``); only the tests and the bench read it to score the labels.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from backend.domain.spec import StoreSpec
from worker.sim.paths import Planner, Track, drive_waypoints
from worker.sim.render import Conditions, Renderer

FPS = 10.0


def render_mapping_run(
    spec: StoreSpec,
    out_dir: Path,
    gt_dir: Path,
    run_id: str,
    legs: Sequence[Sequence[tuple[float, float]]],
    cruise: float = 0.8,
    width: int = 320,
    height: int = 240,
    planner: Planner | None = None,
) -> Path:
    """Drive ``legs`` (a stop and turn between legs) from the entrance; write video + depth."""
    planner = planner or Planner(spec)
    track = Track()
    assert spec.entrance is not None
    track.start(spec.entrance, np.pi / 2)
    for leg in legs:
        drive_waypoints(planner, track, list(leg), cruise)
    times = np.arange(0.5 / FPS, track.duration, 1.0 / FPS)
    smp = track.sample(times)
    rend = Renderer(spec, width, height)
    out_dir.mkdir(parents=True, exist_ok=True)
    gt_dir.mkdir(parents=True, exist_ok=True)
    ddir = out_dir / f"{run_id}_depth"
    ddir.mkdir(exist_ok=True)
    video = out_dir / f"{run_id}.mp4"
    vw = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"mp4v"), FPS, (width, height))
    for i in range(len(times)):
        cond = Conditions(
            noise_sigma=2.0,
            speed_mps=float(smp["speed"][i]),
            turn_rate_rps=float(smp["turn"][i]),
            seed=i,
        )
        rgb, depth = rend.render(
            float(smp["x"][i]), float(smp["y"][i]), float(smp["u"][i]), float(smp["v"][i]), cond
        )
        vw.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)
        cv2.imwrite(str(ddir / f"{i:06d}.png"), mm)
    vw.release()
    np.savez(
        gt_dir / f"{run_id}.npz",
        t=times,
        x=smp["x"],
        y=smp["y"],
        u=smp["u"],
        v=smp["v"],
    )
    return video
