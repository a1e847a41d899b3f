"""`egocart bench render`: vectorized renderer frames/s against a naive per-pixel Python loop."""

from __future__ import annotations

import os
import time

import click
import numpy as np

from worker.sim import textures as tx
from worker.sim.render import Conditions, Renderer
from worker.sim.store import build_demo_store

# What a mapping-day frame goes through after the ray cast: vignette, exposure and white
# balance, motion blur from driving (zoom) and turning (smear), sensor noise and JPEG.
POST_EFFECTS = Conditions(
    exposure=1.02,
    white_balance=(1.05, 1.0, 0.95),
    noise_sigma=2.0,
    speed_mps=1.0,
    turn_rate_rps=0.6,
    exposure_time_s=1 / 30,
    jpeg_quality=85,
    seed=0,
)

POSES = [
    (12.8, 8.0, 0.0, 1.0),
    (12.8, 8.0, 1.0, 0.0),
    (5.0, 12.0, 0.96, 0.28),
    (20.0, 4.5, -1.0, 0.0),
    (27.0, 13.4, 0.0, 1.0),
    (25.1, 2.0, 0.0, 1.0),
    (32.0, 18.0, -0.7, -0.7),
    (8.0, 3.6, 0.6, -0.8),
]


def render_naive(
    r: Renderer, px: float, py: float, u: float, v: float
) -> tuple[np.ndarray, np.ndarray]:
    """The same ray cast, one pixel at a time: per column the ray meets every face, per pixel the
    nearest face covering that height wins (no post effects: compare with ``Renderer._cast``)."""
    u, v = r.check_pose(px, py, u, v)
    f = r.faces
    atlas = r._atlas0
    _nl, nr, nc, _ = atlas.shape
    flat_atlas = atlas.reshape(-1, 3)
    img = np.zeros((r.H, r.W, 3), np.float32)
    depth = np.zeros((r.H, r.W), np.float32)
    for col in range(r.W):
        # Per column: the ray and its crossing with every face (shared by all rows).
        dx, dy = u + r.xc[col] * v, v - r.xc[col] * u
        relx, rely = f.a[:, 0] - px, f.a[:, 1] - py
        denom = dx * f.e[:, 1] - dy * f.e[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (relx * f.e[:, 1] - rely * f.e[:, 0]) / denom
            s = (relx * dy - rely * dx) / denom
        ok_col = ((dx * f.n[:, 0] + dy * f.n[:, 1]) < 0) & (t > 1e-6) & (s >= 0) & (s <= 1)
        for row in range(r.H):
            # Per pixel: the height the ray reaches on each face, and the nearest covering one.
            yr = r.yr[row]
            z = r.cam_h - yr * t
            ok = ok_col & (z >= f.z0) & (z <= f.z1)
            tp = r.cam_h / yr if yr > 0 else (r.ceiling - r.cam_h) / -yr
            if ok.any():
                i = int(np.flatnonzero(ok)[np.argmin(t[ok])])
                ti = float(t[i])
                foot = np.float32(ti) / r.f
                lvl = int(foot * tx.TPPM > 1.6) + int(foot * tx.TPPM > 4.0)
                trow = min(
                    max(int((f.z1[i] - z[i]) / (f.z1[i] - f.z0[i]) * tx.TROWS), 0), tx.TROWS - 1
                )
                tcol = min(max(int(s[i] * f.ncol[i]), 0), int(f.ncol[i]) - 1) + int(f.off[i])
                img[row, col] = flat_atlas[lvl * nr * nc + trow * nc + tcol]
                depth[row, col] = ti
            else:
                wx, wy = px + tp * dx, py + tp * dy
                tex, (hh, ww), ppm = (
                    (r._floor, r._floor_shape, 40) if yr > 0 else (r._ceil, r._ceil_shape, 20)
                )
                c = min(max(int(wx * ppm), 0), ww - 1)
                rr = min(max(int((r.spec.height_m - wy) * ppm), 0), hh - 1)
                fp = np.float32(tp) / r.f * ppm
                lvl = int(fp > 1.6) + int(fp > 4.0)
                img[row, col] = tex.reshape(-1, 3)[lvl * hh * ww + rr * ww + c]
                depth[row, col] = tp
    img *= (1.0 / (1.0 + 0.02 * depth))[..., None]
    return img, depth


@click.command(name="render")
@click.option(
    "--frames", type=int, default=200, show_default=True, help="Vectorized frames to time."
)
@click.option(
    "--naive-frames", type=int, default=2, show_default=True, help="Naive-loop frames to time."
)
@click.option("--width", type=int, default=320, show_default=True)
@click.option("--height", type=int, default=240, show_default=True)
@click.option("--pin/--no-pin", default=True, show_default=True, help="Run on one core.")
def bench_render(frames: int, naive_frames: int, width: int, height: int, pin: bool) -> None:
    """Frames/s of the vectorized renderer (with noise, motion blur and JPEG) and of its ray
    cast alone vs a per-pixel Python loop, on one core, same run."""
    if pin and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    r = Renderer(build_demo_store(), width, height)
    r.render(*POSES[0], POST_EFFECTS)  # warm caches
    t0 = time.perf_counter()
    for i in range(frames):
        r.render(*POSES[i % len(POSES)], POST_EFFECTS)
    vec_s = (time.perf_counter() - t0) / frames
    t0 = time.perf_counter()
    for i in range(frames):
        r._cast(*POSES[i % len(POSES)], r.faces, r._atlas0)
    cast_s = (time.perf_counter() - t0) / frames
    same, max_dd = [], 0.0
    t0 = time.perf_counter()
    for i in range(naive_frames):
        pose = POSES[i % len(POSES)]
        img_n, dep_n = render_naive(r, *pose)
        img_v, dep_v = r._cast(*r_pose(pose), r.faces, r._atlas0)
        same.append(float(np.mean(np.all(np.abs(img_n - img_v) < 0.5, axis=2))))
        max_dd = max(max_dd, float(np.max(np.abs(dep_n - dep_v))))
    naive_s = (time.perf_counter() - t0) / max(naive_frames, 1)
    click.echo(f"resolution {width}x{height}, one core, {len(r.faces.z0)} faces")
    click.echo(
        f"vectorized render + noise, blur, JPEG: {1 / vec_s:8.1f} frames/s  ({vec_s * 1000:.1f} ms)"
    )
    click.echo(
        f"vectorized ray cast only:              {1 / cast_s:8.1f} frames/s  ({cast_s * 1000:.1f} ms)"
    )
    click.echo(
        f"naive per-pixel loop ({naive_frames} frames):        {1 / naive_s:8.3f} frames/s  ({naive_s:.2f} s)"
    )
    click.echo(f"speed-up (ray cast vs naive):          {naive_s / cast_s:8.0f}x")
    click.echo(
        f"agreement with the naive loop: {100 * min(same):.3f}% pixels identical (worst frame), max depth diff {max_dd:.2e} m"
    )
    click.echo(f"goal >= 30 frames/s: {'met' if 1 / vec_s >= 30 else 'NOT met'}")


def r_pose(pose: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    x, y, u, v = pose
    n = float(np.hypot(u, v))
    return x, y, u / n, v / n
