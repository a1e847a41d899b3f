"""`egocart demo-store generate`: the whole synthetic store on disk, same seed, same bytes.

Frames are rendered independently (each from its own seeded conditions), optionally in worker
processes, and written by the parent in order, so the output does not depend on the worker count.
"""

from __future__ import annotations

import concurrent.futures as cf
import datetime as dt
import json
import multiprocessing as mp
import os
import shutil
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from backend.domain.spec import StoreSpec
from backend.domain.trajectory import write_parquet_atomic
from worker.sim import geometry, routes
from worker.sim.paths import Planner, Track, drive_waypoints
from worker.sim.render import Conditions, Figure, Renderer
from worker.sim.sessions import (
    SHORT,
    ShopperProfile,
    ShopperSim,
    dwell_and_visits,
    points_table,
    session_start,
)
from worker.sim.store import build_store, write_store_files
from worker.sim.textures import rng_for

GENERATOR_VERSION = 4
CONDITION_NAMES = ("lighting", "occluders", "rearranged")


@dataclass(frozen=True)
class Preset:
    """Sizes of one generated store."""

    name: str
    width: int
    height: int
    train_runs: int
    test_runs: int
    train_frames: int
    test_frames: int
    sessions: int
    session_fps: float
    scope: str = "full"
    workers: int = 2
    # Shopper-like mapping trips added to the train split (diagonals, stops, departments in a
    # random order): the tours alone only see the store along its aisle lines.
    train_trips: int = 0
    # Shopper-like trips added to the test split (own stop spots, other than the mapping trips')
    test_trips: int = 0


PRESETS: dict[str, Preset] = {
    "tiny": Preset("tiny", 160, 120, 2, 1, 240, 90, 1, 5.0, scope="small", workers=1),
    "demo": Preset("demo", 320, 240, 4, 2, 3000, 1000, 5, 10.0, train_trips=6, test_trips=2),
    "egocart": Preset("egocart", 320, 240, 6, 3, 13360, 6171, 6, 10.0),  # the thesis' counts
    # the whole store at the localizer's input size, for comparing layouts quickly
    "small": Preset("small", 160, 120, 4, 2, 1500, 500, 4, 10.0, train_trips=3, test_trips=1),
}
RUN_FPS = 3.0  # EgoCart frames were extracted at 3 fps
# Lateral offsets (metres) of the tours per direction parity. A held-out tour never retraces a
# training pass: in the same direction it drives >= 0.4 m from every training tour and about 0.3 m
# from the mapping trips where they follow the planner's routes near the aisle centres, and it
# turns from one aisle into the next on other lines across the walkways.
TRAIN_OFFSETS = {0: (-0.4, 0.0, -0.2), 1: (0.4, 0.0, 0.2)}
TEST_OFFSETS = {0: 0.4, 1: -0.4}
TOUR_CLEARANCE_M = (
    0.35  # tours may drive 0.45 m from a shelf face (0.4 m off a 1.8 m aisle's centre)
)
MAPPING_FPS = 10.0  # mapping videos: the whole run, at 10 frames per second
# Mapping trips: short stops, every few seconds of a stop kept (a still cart adds no new views).
MAPPING_TRIP = ShopperProfile(4, 7, (1, 2), 3.0, 0.4, 6.0, 0.3, (0.6, 1.1))
TRIP_STILL_EVERY = 6


@dataclass(frozen=True)
class FrameJob:
    x: float
    y: float
    u: float
    v: float
    cond: Conditions


# --- worker-side rendering -------------------------------------------------------------------

_R: Renderer | None = None


def _init(spec_json: str, width: int, height: int, seed: int) -> None:
    global _R
    _R = Renderer(StoreSpec.model_validate_json(spec_json), width, height, seed=seed)


def _encode(jobs: Sequence[FrameJob], jpeg_quality: int) -> list[tuple[bytes, bytes]]:
    assert _R is not None
    out = []
    for j in jobs:
        rgb, depth = _R.render(j.x, j.y, j.u, j.v, j.cond)
        _ok, jpg = cv2.imencode(".jpg", rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
        mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)
        _ok, png = cv2.imencode(".png", mm, [cv2.IMWRITE_PNG_COMPRESSION, 3])
        out.append((jpg.tobytes(), png.tobytes()))
    return out


def _raw(jobs: Sequence[FrameJob]) -> list[np.ndarray]:
    assert _R is not None
    return [_R.render(j.x, j.y, j.u, j.v, j.cond)[0] for j in jobs]


def _raw_depth(jobs: Sequence[FrameJob]) -> list[tuple[np.ndarray, bytes]]:
    """RGB frames and their depth as 16-bit PNG bytes (millimetres), for the mapping videos."""
    assert _R is not None
    out = []
    for j in jobs:
        rgb, depth = _R.render(j.x, j.y, j.u, j.v, j.cond)
        mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)
        _ok, png = cv2.imencode(".png", mm, [cv2.IMWRITE_PNG_COMPRESSION, 3])
        out.append((rgb, png.tobytes()))
    return out


class Pool:
    """Runs render chunks in order, in-process for one worker, else in forked processes."""

    def __init__(self, spec: StoreSpec, preset: Preset, seed: int, workers: int) -> None:
        self.args = (spec.model_dump_json(), preset.width, preset.height, seed)
        self.workers = workers
        self.ex: cf.ProcessPoolExecutor | None = None
        if workers > 1:
            ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
            self.ex = cf.ProcessPoolExecutor(
                workers, mp_context=ctx, initializer=_init, initargs=self.args
            )
        else:
            _init(*self.args)

    def map(
        self, fn: Callable[..., list], chunks: list[list[FrameJob]], *extra: object
    ) -> Iterator[list]:
        if self.ex is None:
            for c in chunks:
                yield fn(c, *extra)
        else:
            yield from self.ex.map(fn, chunks, *[[e] * len(chunks) for e in extra])

    def close(self) -> None:
        if self.ex is not None:
            self.ex.shutdown()


def _chunks(items: list[FrameJob], size: int = 24) -> list[list[FrameJob]]:
    return [items[i : i + size] for i in range(0, len(items), size)]


# --- runs and conditions -----------------------------------------------------------------------


def _tour_track(
    planner: Planner, spec: StoreSpec, legs: list[list[tuple[float, float]]], cruise: float
) -> Track:
    track = Track()
    assert spec.entrance is not None
    track.start(spec.entrance, np.pi / 2)
    for leg in legs:
        drive_waypoints(planner, track, leg, cruise)
    return track


def _allocate(durations: list[float], total: int) -> list[int]:
    """Frames per run proportional to duration, summing exactly to ``total`` (largest remainder)."""
    d = np.asarray(durations)
    raw = total * d / d.sum()
    n = np.floor(raw).astype(int)
    for i in np.argsort(-(raw - n), kind="stable")[: total - int(n.sum())]:
        n[i] += 1
    return n.tolist()


def nominal(
    rng: np.random.Generator,
    run_exposure: float,
    run_wb: np.ndarray,
    speed: float,
    turn: float,
    seed: int,
) -> Conditions:
    """Mapping-day conditions: small exposure jitter, mild noise, motion blur from the motion."""
    return Conditions(
        exposure=float(run_exposure * rng.uniform(0.97, 1.03)),
        white_balance=(float(run_wb[0]), float(run_wb[1]), float(run_wb[2])),
        noise_sigma=2.0,
        speed_mps=float(speed),
        turn_rate_rps=float(turn),
        seed=seed,
    )


def condition_variant(
    name: str,
    base: Conditions,
    rng: np.random.Generator,
    x: float,
    y: float,
    u: float,
    v: float,
    free: tuple[geometry.Grid, np.ndarray],
) -> Conditions:
    """The same frame under a test condition: lighting, occluders or rearranged shelves."""
    if name == "lighting":
        wb = rng.uniform(0.8, 1.2, 3)
        return Conditions(
            **{
                **asdict(base),
                "occluders": (),
                "exposure": float(np.exp(rng.uniform(np.log(0.45), np.log(1.7)))),
                "white_balance": (float(wb[0]), float(wb[1]), float(wb[2])),
                "noise_sigma": 5.0,
            }
        )
    if name == "occluders":
        grid, blocked = free
        figs = []
        for _ in range(int(rng.integers(1, 4))):
            for _try in range(8):
                d = rng.uniform(1.2, 6.0)
                a = np.arctan2(v, u) + rng.uniform(-0.6, 0.6)
                fx, fy = x + d * np.cos(a), y + d * np.sin(a)
                iy, ix = grid.index(np.array([fx]), np.array([fy]))
                if not blocked[iy[0], ix[0]]:
                    kind = "cart" if rng.random() < 0.35 else "shopper"
                    figs.append(
                        Figure(
                            float(fx),
                            float(fy),
                            float(rng.uniform(0, np.pi)),
                            kind,
                            int(rng.integers(6)),
                        )
                    )
                    break
        return Conditions(**{**asdict(base), "occluders": tuple(figs)})
    if name == "rearranged":
        return Conditions(**{**asdict(base), "occluders": (), "rearranged": 0.35})
    raise ValueError(name)


def tour_plan(split: str, i: int) -> tuple[int, float, bool]:
    """(direction parity, lateral offset, held out) of tour ``i`` of a split."""
    if split == "train":
        parity = i % 2
        return parity, TRAIN_OFFSETS[parity][(i // 2) % 3], False
    parity = (i + 1) % 2
    return parity, TEST_OFFSETS[parity], True


def _runs(
    planner: Planner,
    spec: StoreSpec,
    preset: Preset,
    seed: int,
    split: str,
    tour_fn: routes.TourFn,
) -> list[tuple[str, Track]]:
    n = preset.train_runs if split == "train" else preset.test_runs
    rng = rng_for("runs", split, seed)
    runs = []
    for i in range(n):
        parity, offset, held_out = tour_plan(split, i)
        legs = tour_fn(parity, offset, preset.scope, held_out)
        track = _tour_track(planner, spec, legs, float(rng.uniform(0.7, 0.95)))
        runs.append((f"{split}-{i:02d}", track))
    return runs


def _trips(
    spec: StoreSpec, preset: Preset, seed: int, split: str = "train"
) -> list[tuple[str, Track, np.ndarray]]:
    """Shopper-like trips: mapping trips (train) or held-out trips (test), each with its own stop
    spots and routes, never the sessions' ones."""
    n = preset.train_trips if split == "train" else preset.test_trips
    if n <= 0:
        return []
    # other stop anchors than the sessions' ShopperSim (and than each other)
    sim = ShopperSim(spec, seed + (7919 if split == "train" else 104729))
    out = []
    for i in range(n):
        rng = (
            rng_for("mapping-trip", seed, i) if split == "train" else rng_for("test-trip", seed, i)
        )
        track = sim.plan(rng, MAPPING_TRIP)
        times = np.arange(0.5 / RUN_FPS, track.duration, 1.0 / RUN_FPS)
        smp = track.sample(times)
        still = (np.abs(smp["speed"]) < 1e-3) & (np.abs(smp["turn"]) < 1e-3)
        k_in_stop = np.zeros(len(times), np.int64)
        for j in range(1, len(times)):
            k_in_stop[j] = k_in_stop[j - 1] + 1 if still[j] and still[j - 1] else 0
        keep = ~still | (k_in_stop % TRIP_STILL_EVERY == 0)
        out.append((f"{'trip' if split == 'train' else 'test-trip'}-{i:02d}", track, times[keep]))
    return out


# --- writers -----------------------------------------------------------------------------------


def _write_split(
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
    for chunk in pool.map(_encode, _chunks(jobs), 92):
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


def _mapping_jobs(rid: str, track: Track, seed: int) -> list[FrameJob]:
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


def _write_mapping_video(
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
    for chunk in pool.map(_raw_depth, _chunks(jobs)):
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


def _patch_webm_uid(path: Path, seed_key: str) -> None:
    """Matroska writes a random TrackUID; replace it with a seeded one so the bytes repeat."""
    data = bytearray(path.read_bytes())
    i = data.find(bytes([0x73, 0xC5, 0x88]))
    if i < 0:
        return
    old = bytes(data[i + 3 : i + 11])
    new = (rng_for("webm", seed_key).integers(1, 2**63, dtype=np.int64)).item().to_bytes(8, "big")
    path.write_bytes(bytes(data).replace(old, new))


def _write_session(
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
    webm = cv2.VideoWriter(str(out / "video.webm"), cv2.VideoWriter.fourcc(*"VP80"), fps, size)
    for chunk in pool.map(_raw, _chunks(jobs)):
        for rgb in chunk:
            bgr = np.ascontiguousarray(rgb[..., ::-1])
            mp4.write(bgr)
            webm.write(bgr)
        tick(len(chunk))
    mp4.release()
    webm.release()
    _patch_webm_uid(out / "video.webm", f"{sid}-{seed}")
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


# --- entry points --------------------------------------------------------------------------------


SessionPlan = tuple[str, dt.datetime, Track]


def _plan_sessions(
    sim: ShopperSim, seed: int, numbers: Iterable[int], start_date: dt.date, days: int
) -> list[SessionPlan]:
    """Session id, start time and track of shopper session number i (gt-SEED-iii) per number."""
    plans = []
    for i in numbers:
        rng = rng_for("gt-session", seed, i)
        track = sim.plan(rng, SHORT)
        plans.append(
            (f"gt-{seed}-{i:03d}", session_start(rng, start_date, days, track.duration), track)
        )
    return plans


def _session_frames(preset: Preset, plans: Sequence[SessionPlan]) -> int:
    return sum(len(np.arange(0.0, tr.duration, 1.0 / preset.session_fps)) for _s, _st, tr in plans)


def _ticker(total: int, progress: Callable[[int, int], None] | None) -> Callable[[int], None]:
    """A callback that adds rendered frames and reports (done, total) to ``progress``."""
    done = 0

    def tick(n: int) -> None:
        nonlocal done
        done += n
        if progress:
            progress(done, total)

    return tick


def generate(
    out: Path,
    seed: int = 0,
    preset: str = "demo",
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    start_date: dt.date = dt.date(2024, 3, 4),
    days: int = 7,
    layout: str = "egocart",
    mapping_videos: bool = True,
) -> dict[str, object]:
    """Write the demo store (store.json, images, EgoCart splits, condition splits, sessions and,
    with ``mapping_videos``, a pose-free video + depth of every training run) to ``out``.

    ``layout``: egocart (the EgoCart-like store), a named parametric layout, or random (a plan
    drawn from the family with ``seed``); see `worker.sim.layouts`."""
    pr = PRESETS[preset]
    nworkers = workers or pr.workers
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for sub in ("train_set", "test_set", "test_conditions", "sessions", "mapping"):
        shutil.rmtree(out / sub, ignore_errors=True)
    base_spec, lay_desc = build_store(layout, seed)
    spec = write_store_files(base_spec, out, layout=lay_desc)
    tour_fn = routes.tours_for(layout, seed)
    planner = Planner(spec, clearance_m=TOUR_CLEARANCE_M, smooth_margin_m=0.3)
    sim = ShopperSim(spec, seed)
    grid = geometry.Grid.for_spec(spec, 0.1)
    gx, gy = grid.centres()
    fig_blocked = geometry.blocked(spec, gx, gy, 0.35)

    tracks: dict[str, Track] = {}

    def frames_for(
        split: str, target: int
    ) -> tuple[list[dict[str, object]], list[FrameJob], list[dict[str, object]]]:
        runs = _runs(planner, spec, pr, seed, split, tour_fn)
        counts = _allocate([tr.duration for _r, tr in runs], target)
        plans = [
            (rid, tr, (np.arange(n) + 0.5) * (tr.duration / n))
            for (rid, tr), n in zip(runs, counts, strict=True)
        ]
        plans += _trips(spec, pr, seed, split)
        frames: list[dict[str, object]] = []
        jobs: list[FrameJob] = []
        run_info: list[dict[str, object]] = []
        for rid, tr, times in plans:
            n = len(times)
            smp = tr.sample(times)
            zone = geometry.zone_of(spec, smp["x"], smp["y"])
            rr = rng_for("run-cond", rid, seed)
            run_exp, run_wb = float(rr.uniform(0.92, 1.08)), rr.uniform(0.97, 1.03, 3)
            run_info.append(
                {
                    "run_id": rid,
                    "split": split,
                    "frames": n,
                    "duration_s": round(tr.duration, 3),
                    "fps": round(n / tr.duration, 4),
                    "kind": "trip" if "trip" in rid else "tour",
                }
            )
            tracks[rid] = tr
            for k in range(n):
                idx = len(frames)
                frng = rng_for("frame", rid, k, seed)
                cond = nominal(
                    frng,
                    run_exp,
                    run_wb,
                    smp["speed"][k],
                    smp["turn"][k],
                    int(frng.integers(2**31)),
                )
                jobs.append(
                    FrameJob(
                        float(smp["x"][k]),
                        float(smp["y"][k]),
                        float(smp["u"][k]),
                        float(smp["v"][k]),
                        cond,
                    )
                )
                frames.append(
                    {
                        "line": idx,
                        "rgb": f"rgb/{idx:06d}.jpg",
                        "depth": f"depth/{idx:06d}.png",
                        "run_id": rid,
                        "frame_in_run": k,
                        "t": float(times[k]),
                        "fps": round(n / tr.duration, 4),
                        "x": float(smp["x"][k]),
                        "y": float(smp["y"][k]),
                        "u": float(smp["u"][k]),
                        "v": float(smp["v"][k]),
                        "zone_id": int(zone[k]),
                        "speed_mps": float(smp["speed"][k]),
                        "turn_rate_rps": float(smp["turn"][k]),
                    }
                )
        return frames, jobs, run_info

    train = frames_for("train", pr.train_frames)
    test = frames_for("test", pr.test_frames)
    sessions = _plan_sessions(sim, seed, range(pr.sessions), start_date, days)
    mapping_jobs = (
        [
            (str(r["run_id"]), _mapping_jobs(str(r["run_id"]), tracks[str(r["run_id"])], seed))
            for r in train[2]
        ]
        if mapping_videos
        else []
    )
    total = len(train[1]) + len(test[1]) * (1 + len(CONDITION_NAMES))
    total += _session_frames(pr, sessions) + sum(len(j) for _r, j in mapping_jobs)
    tick = _ticker(total, progress)
    pool = Pool(spec, pr, seed, nworkers)
    try:
        _write_split(out / "train_set", "train_set.txt", spec, train[0], train[1], pool, tick)
        _write_split(out / "test_set", "test_set.txt", spec, test[0], test[1], pool, tick)
        for name in CONDITION_NAMES:
            jobs = []
            for fr, job in zip(test[0], test[1], strict=True):
                crng = rng_for("condition", name, fr["line"], seed)
                jobs.append(
                    FrameJob(
                        job.x,
                        job.y,
                        job.u,
                        job.v,
                        condition_variant(
                            name, job.cond, crng, job.x, job.y, job.u, job.v, (grid, fig_blocked)
                        ),
                    )
                )
            _write_split(
                out / "test_conditions" / name, "test_set.txt", spec, test[0], jobs, pool, tick
            )
        metas = [
            _write_session(out / "sessions" / sid, spec, sid, start, tr, pr, pool, seed, tick)
            for sid, start, tr in sessions
        ]
        mapping = [
            _write_mapping_video(out / "mapping", rid, jobs, pr, pool, tick)
            for rid, jobs in mapping_jobs
        ]
    finally:
        pool.close()
    manifest = {
        "generator_version": GENERATOR_VERSION,
        "preset": pr.name,
        "seed": seed,
        "store_slug": spec.slug,
        "layout": lay_desc,
        "mapping_videos": mapping_videos,
        "resolution": [pr.width, pr.height],
        "hfov_deg": 90.0,
        "camera_height_m": spec.camera_height_m,
        "counts": {
            "train": len(train[0]),
            "test": len(test[0]),
            **{f"test_{n}": len(test[0]) for n in CONDITION_NAMES},
            "sessions": len(metas),
            "session_frames": sum(int(m["frame_count"]) for m in metas),  # type: ignore[call-overload]
            "mapping_videos": len(mapping),
            "mapping_frames": sum(int(m["frames"]) for m in mapping),  # type: ignore[call-overload]
        },
        "runs": train[2] + test[2],
        "mapping": mapping,
        "conditions": {
            "train": "tours along every aisle plus shopper-like mapping trips (own stop spots, every 6th frame of a stop kept); exposure x U(0.92,1.08) per run and x U(0.97,1.03) per frame, white balance +-3% per run, noise sigma 2, motion blur from speed and turn rate, JPEG q92",
            "test": "as train (nominal); held-out tours >= 0.4 m (lateral) from every training tour driven in the same direction, aisles in the opposite column order (other crossings), plus shopper-like trips with their own stop spots",
            "mapping": "every training run (tours and trips) as a plain mp4v video at 10 fps along its whole path, nominal conditions, depth as 16-bit PNG millimetres per video frame; no poses",
            "lighting": "exposure log-uniform 0.45-1.7, white balance 0.8-1.2 per channel, noise sigma 5",
            "occluders": "1-3 shoppers or carts 1.2-6 m ahead within +-34 deg of the heading",
            "rearranged": "35% of product facing groups changed since the mapping day",
            "sessions": "exposure 0.85-1.15 and white balance +-6% per session, noise sigma 2.5, motion blur, 6 static shoppers/carts",
        },
        "sessions": metas,
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def generate_sessions(
    out: Path,
    seed: int = 0,
    preset: str = "demo",
    first: int = 100,
    count: int = 8,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    start_date: dt.date = dt.date(2024, 3, 4),
    days: int = 7,
    layout: str = "egocart",
) -> list[dict[str, object]]:
    """More shopper sessions of the same store and seed, numbered from ``first`` (the demo's own
    are 0..sessions-1), with store.json beside them: held-out material for measuring dwell."""
    pr = PRESETS[preset]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base_spec, lay_desc = build_store(layout, seed)
    spec = write_store_files(base_spec, out, layout=lay_desc)
    sim = ShopperSim(spec, seed)
    plans = _plan_sessions(sim, seed, range(first, first + count), start_date, days)
    tick = _ticker(_session_frames(pr, plans), progress)
    pool = Pool(spec, pr, seed, workers or pr.workers)
    try:
        return [
            _write_session(out / "sessions" / sid, spec, sid, start, tr, pr, pool, seed, tick)
            for sid, start, tr in plans
        ]
    finally:
        pool.close()


def is_current(
    manifest: dict[str, object], preset: str, seed: int, layout: str, mapping_videos: bool
) -> bool:
    """Whether a store's manifest.json says it was made with these settings by this version."""
    lay = manifest.get("layout")
    return (
        manifest.get("preset") == preset
        and manifest.get("seed") == seed
        and manifest.get("generator_version") == GENERATOR_VERSION
        and isinstance(lay, dict)
        and lay.get("name") == layout
        and manifest.get("mapping_videos") == mapping_videos
    )


def ensure_demo_store(
    out: Path,
    seed: int = 0,
    preset: str = "demo",
    workers: int | None = None,
    layout: str = "egocart",
    mapping_videos: bool = False,
) -> StoreSpec:
    """Generate the demo store into ``out`` unless a matching one is already there; returns its spec.

    Mapping videos are off by default here (`make demo` does not need them; they add about one
    rendered frame per 0.1 s of every training run)."""
    out = Path(out)
    man = out / "manifest.json"
    if man.exists() and is_current(
        json.loads(man.read_text()), preset, seed, layout, mapping_videos
    ):
        return StoreSpec.load(out / "store.json")
    tmp = out.with_name(out.name + f".tmp{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    generate(tmp, seed, preset, workers, layout=layout, mapping_videos=mapping_videos)
    shutil.rmtree(out, ignore_errors=True)
    os.replace(tmp, out)
    return StoreSpec.load(out / "store.json")
