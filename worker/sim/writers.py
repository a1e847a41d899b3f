"""Writers of the generated store: EgoCart-format splits, mapping videos with depth, sessions."""

from __future__ import annotations

import datetime as dt
import json
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from backend.domain.spec import StoreSpec
from backend.domain.trajectory import write_parquet_atomic
from worker.sim import geometry
from worker.sim.conditions import nominal
from worker.sim.paths import Track
from worker.sim.pool import FrameJob, Pool, chunks, encode_frames, render_rgb, render_rgb_depth
from worker.sim.presets import Preset
from worker.sim.render import Conditions, Figure
from worker.sim.sessions import dwell_and_visits, points_table
from worker.sim.textures import rng_for

MAPPING_FPS = 10.0  # mapping videos: the whole run, at 10 frames per second


def write_split(
    out: Path,
    txt_name: str,
    spec: StoreSpec,
    frames: list[dict[str, object]],
    jobs: list[FrameJob],
    pool: Pool,
    tick: Callable[[int], None],
) -> None:
    (out / "rgb").mkdir(parents=True, exist_ok=True)
    (out / "depth").mkdir(parents=True, exist_ok=True)
    lines = []
    i = 0
    for chunk in pool.map(encode_frames, chunks(jobs), 92):
        for jpg, png in chunk:
            fr = frames[i]
            (out / str(fr["rgb"])).write_bytes(jpg)
            (out / str(fr["depth"])).write_bytes(png)
            lines.append(
                f"{fr['rgb']} {fr['depth']} {fr['x']:.6f} {fr['y']:.6f} {fr['u']:.9f} {fr['v']:.9f} {fr['zone_id']}"
            )
            i += 1
        tick(len(chunk))
    (out / txt_name).write_text("\n".join(lines) + "\n")
    table = pa.Table.from_pylist(frames)
    pq.write_table(table, out / "frames.parquet", compression="zstd")


def mapping_video_jobs(rid: str, track: Track, seed: int) -> list[FrameJob]:
    """Every 0.1 s of a training run, under the run's nominal (mapping-day) conditions."""
    times = np.arange(0.0, track.duration, 1.0 / MAPPING_FPS)
    smp = track.sample(times)
    rr = rng_for("run-cond", rid, seed)
    run_exp, run_wb = float(rr.uniform(0.92, 1.08)), rr.uniform(0.97, 1.03, 3)
    jobs = []
    for k in range(len(times)):
        frng = rng_for("mapping-frame", rid, k, seed)
        cond = nominal(
            frng, run_exp, run_wb, smp["speed"][k], smp["turn"][k], int(frng.integers(2**31))
        )
        jobs.append(
            FrameJob(
                float(smp["x"][k]), float(smp["y"][k]), float(smp["u"][k]), float(smp["v"][k]), cond
            )
        )
    return jobs


def write_mapping_video(
    out: Path,
    rid: str,
    jobs: list[FrameJob],
    preset: Preset,
    pool: Pool,
    tick: Callable[[int], None],
) -> dict[str, object]:
    """``out/<rid>.mp4`` (mp4v, 10 fps) and ``out/<rid>_depth/NNNNNN.png``: no poses."""
    depth_dir = out / f"{rid}_depth"
    depth_dir.mkdir(parents=True, exist_ok=True)
    size = (preset.width, preset.height)
    video = out / f"{rid}.mp4"
    mp4 = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"mp4v"), MAPPING_FPS, size)
    k = 0
    for chunk in pool.map(render_rgb_depth, chunks(jobs)):
        for rgb, png in chunk:
            mp4.write(np.ascontiguousarray(rgb[..., ::-1]))
            (depth_dir / f"{k:06d}.png").write_bytes(png)
            k += 1
        tick(len(chunk))
    mp4.release()
    return {
        "run_id": rid,
        "video": f"mapping/{rid}.mp4",
        "depth": f"mapping/{rid}_depth",
        "frames": k,
        "fps": MAPPING_FPS,
    }


def patch_webm_uid(path: Path, seed_key: str) -> None:
    """Matroska writes a random TrackUID; replace it with a seeded one so the bytes repeat."""
    data = bytearray(path.read_bytes())
    i = data.find(bytes([0x73, 0xC5, 0x88]))
    if i < 0:
        return
    old = bytes(data[i + 3 : i + 11])
    new = (rng_for("webm", seed_key).integers(1, 2**63, dtype=np.int64)).item().to_bytes(8, "big")
    path.write_bytes(bytes(data).replace(old, new))


def write_session(
    out: Path,
    spec: StoreSpec,
    sid: str,
    start: dt.datetime,
    track: Track,
    preset: Preset,
    pool: Pool,
    seed: int,
    tick: Callable[[int], None],
) -> dict[str, object]:
    out.mkdir(parents=True, exist_ok=True)
    rng = rng_for("session-render", sid, seed)
    fps = preset.session_fps
    times = np.arange(0.0, track.duration, 1.0 / fps)
    smp = track.sample(times)
    # a few other shoppers and carts parked away from this cart's path
    gx, gy = np.meshgrid(np.arange(0.5, spec.width_m, 0.5), np.arange(0.5, spec.height_m, 0.5))
    planner_free = ~geometry.blocked(spec, gx, gy, 0.5)
    cand = np.flatnonzero(planner_free.ravel())
    figs: list[Figure] = []
    for c in rng.permutation(cand)[:200]:
        fx, fy = float(gx.ravel()[c]), float(gy.ravel()[c])
        if np.min(np.hypot(smp["x"] - fx, smp["y"] - fy)) > 1.2:
            figs.append(
                Figure(
                    fx,
                    fy,
                    float(rng.uniform(0, np.pi)),
                    "cart" if rng.random() < 0.4 else "shopper",
                    int(rng.integers(6)),
                )
            )
        if len(figs) >= 6:
            break
    exposure = float(rng.uniform(0.85, 1.15))
    wb = rng.uniform(0.94, 1.06, 3)
    jobs = [
        FrameJob(
            float(smp["x"][k]),
            float(smp["y"][k]),
            float(smp["u"][k]),
            float(smp["v"][k]),
            Conditions(
                exposure=exposure,
                white_balance=(float(wb[0]), float(wb[1]), float(wb[2])),
                noise_sigma=2.5,
                speed_mps=float(smp["speed"][k]),
                turn_rate_rps=float(smp["turn"][k]),
                occluders=tuple(figs),
                seed=int(rng_for("noise", sid, k, seed).integers(2**31)),
            ),
        )
        for k in range(len(times))
    ]
    size = (preset.width, preset.height)
    mp4 = cv2.VideoWriter(str(out / "video.mp4"), cv2.VideoWriter.fourcc(*"mp4v"), fps, size)
    webm = (
        cv2.VideoWriter(str(out / "video.webm"), cv2.VideoWriter.fourcc(*"VP80"), fps, size)
        if preset.webm
        else None
    )
    for chunk in pool.map(render_rgb, chunks(jobs)):
        for rgb in chunk:
            bgr = np.ascontiguousarray(rgb[..., ::-1])
            mp4.write(bgr)
            if webm is not None:
                webm.write(bgr)
        tick(len(chunk))
    mp4.release()
    if webm is not None:
        webm.release()
        patch_webm_uid(out / "video.webm", f"{sid}-{seed}")
    table = points_table(spec, sid, start, smp, "ground_truth")
    write_parquet_atomic(table, out / "trajectory.parquet")
    pacsv.write_csv(table, out / "trajectory.csv")
    names = {z.id: z.name for z in spec.zones}
    zone_ids = np.asarray(table.column("zone_id").to_numpy())
    dwell, visits = dwell_and_visits(zone_ids, times, track.duration, names)
    (out / "dwell.json").write_text(json.dumps(dwell, indent=2) + "\n")
    (out / "visits.json").write_text(json.dumps(visits, indent=2) + "\n")
    meta = {
        "session_id": sid,
        "store_id": spec.slug,
        "start_ts": start.strftime("%Y-%m-%dT%H:%M:%SZ"),
        "fps": fps,
        "frame_count": len(times),
        "width": preset.width,
        "height": preset.height,
        "duration_s": round(track.duration, 3),
        "source": "ground_truth",
    }
    (out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    return meta
