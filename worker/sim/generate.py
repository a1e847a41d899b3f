"""`egocart demo-store generate`: the whole synthetic store on disk, same seed, same bytes.

Frames are rendered independently (each from its own seeded conditions), optionally in worker
processes, and written by the parent in order, so the output does not depend on the worker count.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import shutil
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np

from backend.domain.spec import StoreSpec
from worker.sim import geometry, routes
from worker.sim.conditions import CONDITION_NAMES, condition_variant, nominal
from worker.sim.paths import Planner, Track, drive_waypoints
from worker.sim.pool import FrameJob, Pool
from worker.sim.presets import PRESETS, Preset
from worker.sim.sessions import (
    SHORT,
    ShopperProfile,
    ShopperSim,
    session_start,
)
from worker.sim.store import build_store, write_store_files
from worker.sim.textures import rng_for
from worker.sim.writers import mapping_video_jobs, write_mapping_video, write_session, write_split

GENERATOR_VERSION = 4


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
# Mapping trips: short stops, every few seconds of a stop kept (a still cart adds no new views).
MAPPING_TRIP = ShopperProfile(4, 7, (1, 2), 3.0, 0.4, 6.0, 0.3, (0.6, 1.1))
TRIP_STILL_EVERY = 6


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


def _split_frames(
    planner: Planner,
    spec: StoreSpec,
    pr: Preset,
    seed: int,
    split: str,
    target: int,
    tour_fn: Callable[..., list[list[tuple[float, float]]]],
    tracks: dict[str, Track],
) -> tuple[list[dict[str, object]], list[FrameJob], list[dict[str, object]]]:
    """A split's frames (EgoCart rows), their render jobs and run summaries; adds its tracks."""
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


def _condition_jobs(
    name: str,
    frames: list[dict[str, object]],
    jobs: list[FrameJob],
    seed: int,
    free: tuple[geometry.Grid, np.ndarray],
) -> list[FrameJob]:
    """The held-out frames' render jobs under test condition ``name`` (same poses)."""
    out = []
    for fr, job in zip(frames, jobs, strict=True):
        crng = rng_for("condition", name, fr["line"], seed)
        cond = condition_variant(name, job.cond, crng, job.x, job.y, job.u, job.v, free)
        out.append(FrameJob(job.x, job.y, job.u, job.v, cond))
    return out


def _manifest(
    pr: Preset,
    seed: int,
    spec: StoreSpec,
    lay_desc: dict[str, object],
    mapping_videos: bool,
    test_splits: bool,
    train: tuple[list[dict[str, object]], list[FrameJob], list[dict[str, object]]],
    test: tuple[list[dict[str, object]], list[FrameJob], list[dict[str, object]]],
    metas: list[dict[str, object]],
    mapping: list[dict[str, object]],
) -> dict[str, object]:
    """manifest.json: what was generated, with counts, runs and the conditions in words."""
    return {
        "generator_version": GENERATOR_VERSION,
        "preset": pr.name,
        "seed": seed,
        "store_slug": spec.slug,
        "layout": lay_desc,
        "mapping_videos": mapping_videos,
        # False: test_set/ and test_conditions/ were not written (`make demo` does not need them;
        # `egocart demo-store generate --if-stale` adds them later, the same bytes as a full run)
        "test_splits": test_splits,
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
    test_splits: bool = True,
    tests_only: bool = False,
) -> dict[str, object]:
    """Write the demo store (store.json, images, EgoCart splits, condition splits, sessions and,
    with ``mapping_videos``, a pose-free video + depth of every training run) to ``out``.

    ``layout``: egocart (the EgoCart-like store), a named parametric layout, or random (a plan
    drawn from the family with ``seed``); see `worker.sim.layouts`.

    ``test_splits=False`` leaves out test_set/ and test_conditions/ (37 % of the demo preset's
    frames; only the localization bench reads them). ``tests_only`` adds just those two to a
    store generated without them: every frame is rendered from its own seeded conditions, so they
    are the bytes a full run writes, and nothing else in ``out`` is touched."""
    pr = PRESETS[preset]
    nworkers = workers or pr.workers
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if tests_only:
        test_splits = True
    tests = ("test_set", "test_conditions")
    for sub in tests if tests_only else ("train_set", *tests, "sessions", "mapping"):
        shutil.rmtree(out / sub, ignore_errors=True)
    base_spec, lay_desc = build_store(layout, seed)
    spec = write_store_files(base_spec, out, layout=lay_desc) if not tests_only else base_spec
    if tests_only:
        spec = StoreSpec.load(out / "store.json")
    tour_fn = routes.tours_for(layout, seed)
    planner = Planner(spec, clearance_m=TOUR_CLEARANCE_M, smooth_margin_m=0.3)
    sim = ShopperSim(spec, seed)
    grid = geometry.Grid.for_spec(spec, 0.1)
    gx, gy = grid.centres()
    fig_blocked = geometry.blocked(spec, gx, gy, 0.35)

    tracks: dict[str, Track] = {}

    train = _split_frames(planner, spec, pr, seed, "train", pr.train_frames, tour_fn, tracks)
    test = _split_frames(planner, spec, pr, seed, "test", pr.test_frames, tour_fn, tracks)
    sessions = _plan_sessions(sim, seed, range(pr.sessions), start_date, days)
    mapping_jobs = (
        [
            (str(r["run_id"]), mapping_video_jobs(str(r["run_id"]), tracks[str(r["run_id"])], seed))
            for r in train[2]
        ]
        if mapping_videos
        else []
    )
    if tests_only:
        sessions, mapping_jobs = [], []
    total = len(train[1]) if not tests_only else 0
    total += len(test[1]) * (1 + len(CONDITION_NAMES)) if test_splits else 0
    total += _session_frames(pr, sessions) + sum(len(j) for _r, j in mapping_jobs)
    tick = _ticker(total, progress)
    pool = Pool(spec, pr, seed, nworkers)
    try:
        if not tests_only:
            write_split(out / "train_set", "train_set.txt", spec, train[0], train[1], pool, tick)
        if test_splits:
            write_split(out / "test_set", "test_set.txt", spec, test[0], test[1], pool, tick)
            for name in CONDITION_NAMES:
                jobs = _condition_jobs(name, test[0], test[1], seed, (grid, fig_blocked))
                write_split(
                    out / "test_conditions" / name, "test_set.txt", spec, test[0], jobs, pool, tick
                )
        metas = [
            write_session(out / "sessions" / sid, spec, sid, start, tr, pr, pool, seed, tick)
            for sid, start, tr in sessions
        ]
        mapping = [
            write_mapping_video(out / "mapping", rid, jobs, pr, pool, tick)
            for rid, jobs in mapping_jobs
        ]
    finally:
        pool.close()
    if tests_only:
        manifest = json.loads((out / "manifest.json").read_text())
        manifest["test_splits"] = True
    else:
        manifest = _manifest(
            pr, seed, spec, lay_desc, mapping_videos, test_splits, train, test, metas, mapping
        )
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
            write_session(out / "sessions" / sid, spec, sid, start, tr, pr, pool, seed, tick)
            for sid, start, tr in plans
        ]
    finally:
        pool.close()


def is_current(
    manifest: dict[str, object],
    preset: str,
    seed: int,
    layout: str,
    mapping_videos: bool,
    test_splits: bool = True,
) -> bool:
    """Whether a store's manifest.json says it was made with these settings by this version
    (a store that has its test splits also serves a request without them)."""
    return is_current_but_tests(manifest, preset, seed, layout, mapping_videos) and (
        not test_splits or manifest.get("test_splits", True) is True
    )


def is_current_but_tests(
    manifest: dict[str, object], preset: str, seed: int, layout: str, mapping_videos: bool
) -> bool:
    """is_current, whether or not the test splits were written."""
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
