"""`egocart bench throughput`: the real localize job, timed per stage, idle and beside a CPU hog.

Each demo session video is re-encoded at the asked sizes (MPEG-4, the source's frame rate,
optionally cut to --seconds), registered in a scratch data dir exactly as an upload is, and
run through `worker.jobs.localize.run` (probe, model load, the one decode pass with playback
frames and face blurring, inference, smoothing, Parquet hand-off, DB writes), in this process:
the child's interpreter start and `import torch` (a few seconds a job) are not in these figures;
--slots measures them too. The same videos run twice in the
same process: idle, then with a hog of one spinning process per core at normal priority. The
report is wall seconds per video minute, per stage, the real-time factor, and hog / idle. One
untimed job runs first (the process's first job pays for its first database and Parquet use).
With --slots, the same videos also go through real worker processes (`egocart worker
--concurrency N`), and the report compares total throughput per slot count. With
--compare-haar, each condition also runs with the face detector used before BlazeFace (three
Haar cascade passes, worker.sweeps.face_detector), and with --compare-decode-ahead decoding in
turns with the backbone instead of on its own thread (as before round 6, docs/throughput.md),
in turns in the same process. With --h264-ffmpeg PATH the inputs are H.264 (what real uploads
are; its decoder runs on threads, MPEG-4's does not), written by that ffmpeg binary.

With --upload-to-ready (the default), the same videos are also uploaded over HTTP to a real
`egocart serve` and `egocart worker` (worker/upload_to_ready.py), idle and beside the hog: the
time from the upload's first byte to the session ready, what a user waits for, split into the
upload, waiting for the worker, the job (its child's start included) and the ingest. Each load's
uploads run right after its in-process runs (idle, then beside the hog), so the idle uploads never
follow a hog run.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import click
import cv2

from backend.loadtest.hog import cpu_hog

# "decode + infer" is the one streaming pass (decoding, the backbone batch by batch, the heads);
# "face blur" is what the job waits for the playback frames: blurring runs on threads beside that
# pass and the smoothing, and only the pass's waits for room in their queue and what is left
# after smoothing add to the job's time.
STAGES = ("probe", "decode + infer", "smooth", "face blur", "write")
_STAGE_OF = {"frames": "face blur", "decode": "decode + infer", "infer": "decode + infer"}


@dataclass
class JobTiming:
    video: str
    size: str
    video_s: float
    wall_s: float
    stages: dict[str, float] = field(default_factory=dict)
    blur_thread_s: float = 0.0  # face blurring + JPEG on the playback thread (overlapped)

    @property
    def per_minute(self) -> float:
        return self.wall_s / (self.video_s / 60.0)


def reencode(src: Path, dest: Path, size: tuple[int, int], seconds: float) -> float:
    """Write `src` at `size` (MPEG-4, same fps), cut to `seconds` if > 0; returns its duration."""
    cap = cv2.VideoCapture(str(src))
    fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    if fps <= 0:
        raise click.ClickException(f"{src}: no frame rate")
    writer = cv2.VideoWriter(str(dest), cv2.VideoWriter.fourcc(*"mp4v"), fps, size)
    n = 0
    limit = int(seconds * fps) if seconds > 0 else None
    try:
        while limit is None or n < limit:
            ok, frame = cap.read()
            if not ok:
                break
            if (frame.shape[1], frame.shape[0]) != size:
                frame = cv2.resize(frame, size, interpolation=cv2.INTER_LINEAR)
            writer.write(frame)
            n += 1
    finally:
        cap.release()
        writer.release()
    if n == 0:
        raise click.ClickException(f"{src}: no frame decoded")
    return n / fps


def to_h264(ffmpeg: Path, src: Path, dest: Path) -> None:
    """`src` re-encoded as H.264 (what cart cameras and phones record; OpenCV here cannot write
    it) by an ffmpeg binary built with libx264, e.g. the one the imageio-ffmpeg wheel ships. A
    measuring aid only: the product never runs it."""
    cmd = [str(ffmpeg), "-loglevel", "error", "-y", "-i", str(src), "-c:v", "libx264"]
    cmd += ["-preset", "veryfast", "-crf", "23", "-pix_fmt", "yuv420p", str(dest)]
    run = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise click.ClickException(f"{ffmpeg} could not write H.264: {run.stderr.strip()[-300:]}")


def _scratch(root: Path, store_dir: Path, model_dir: Path, name: str):  # type: ignore[no-untyped-def]
    from backend.core.settings import Settings
    from backend.db.migrate import upgrade
    from backend.db.session import session_scope
    from backend.modelversions.service import register_model_version
    from backend.stores.service import register_store_dir

    settings = Settings(data_dir=root / name, database_url="", keep_raw_videos_days=1.0)
    settings.ensure_dirs()
    upgrade(settings.sqlalchemy_url)
    metrics_file = model_dir / "metrics.json"
    metrics = json.loads(metrics_file.read_text()) if metrics_file.is_file() else {}
    with session_scope(settings.sqlalchemy_url) as db:
        store = register_store_dir(db, source_dir=store_dir, stores_root=settings.stores_dir)
        slug = store.id
    with session_scope(settings.sqlalchemy_url) as db:
        register_model_version(db, store_id=slug, path=str(model_dir), metrics=metrics)
    return settings, slug


def _enqueue(settings, slug: str, videos: list[Path]) -> None:  # type: ignore[no-untyped-def]
    from backend.db.session import session_scope
    from backend.videos.service import accept_local_file

    for v in videos:
        with session_scope(settings.sqlalchemy_url) as db:
            accept_local_file(db, settings=settings, path=v, store_id=slug, recorded_at=None)


# what a run changes against the product's job (--compare-haar, --compare-decode-ahead)
VARIANTS = {"haar": "BlazeFace / Haar job time", "in turns": "decode ahead / in turns job time"}


@contextlib.contextmanager
def _variant(name: str):  # type: ignore[no-untyped-def]
    """The product's job (""), or one thing of it as it was before, for the jobs run inside:
    "haar", the face detector used before BlazeFace; "in turns", decoding in turns with the
    backbone instead of on its own thread (``EGOCART_DECODE_AHEAD=0``)."""
    import worker.privacy.faces as faces

    if name == "":
        yield
    elif name == "haar":
        from worker.sweeps.face_detector import haar_detector

        saved = faces.detect_faces
        faces.detect_faces = haar_detector()  # type: ignore[assignment]
        try:
            yield
        finally:
            faces.detect_faces = saved  # type: ignore[assignment]
    elif name == "in turns":
        before = os.environ.get("EGOCART_DECODE_AHEAD")
        os.environ["EGOCART_DECODE_AHEAD"] = "0"
        try:
            yield
        finally:
            if before is None:
                os.environ.pop("EGOCART_DECODE_AHEAD", None)
            else:
                os.environ["EGOCART_DECODE_AHEAD"] = before
    else:
        raise ValueError(f"unknown variant {name!r}")


def run_jobs_in_process(
    settings, slug: str, videos: list[tuple[Path, str, float]]
) -> list[JobTiming]:  # type: ignore[no-untyped-def]
    """Run the localize job function on each video; stage times from its progress reports."""
    import worker.jobs.localize as job_mod
    from backend.jobs.queue import JobQueue
    from worker.jobs.context import JobContext
    from worker.localize.pipeline import _cached_localizer
    from worker.video.thumbnails import PlaybackWriter

    blur_s = [0.0, 0.0]  # blur threads' seconds, the decode pass's waits for them

    class TimedWriter(PlaybackWriter):
        def commit(self) -> dict[str, int]:
            blur_s[:] = [self.seconds, self.waited]
            return super().commit()

    class TimedContext(JobContext):
        marks: list[tuple[str, float]]

        def progress(self, percent: float, stage: str, *, force: bool = False) -> None:
            if not self.marks or self.marks[-1][0] != stage:
                self.marks.append((stage, time.perf_counter()))
            super().progress(percent, stage, force=force)

    _enqueue(settings, slug, [v for v, _, _ in videos])
    queue = JobQueue(settings.sqlalchemy_url, lease_seconds=settings.job_lease_seconds)
    out: list[JobTiming] = []
    saved = job_mod.PlaybackWriter
    job_mod.PlaybackWriter = TimedWriter  # type: ignore[misc]
    try:
        for path, size, video_s in videos:
            job = queue.claim("bench")
            if job is None:
                raise click.ClickException("the bench's upload made no localize job")
            ctx = TimedContext(job=job, worker_id="bench", settings=settings, queue=queue)
            ctx.marks = []
            blur_s[:] = [0.0, 0.0]
            _cached_localizer.cache_clear()  # each job child loads the model: so does each run
            t0 = time.perf_counter()
            job_mod.run(ctx)
            end = time.perf_counter()
            queue.succeed(job.id, "bench")
            stages: dict[str, float] = {}
            marks = [*ctx.marks, ("end", end)]
            for (stage, a), (_, b) in itertools.pairwise(marks):
                key = _STAGE_OF.get(stage, stage)
                stages[key] = stages.get(key, 0.0) + (b - a)
            # the decode pass waited for the blur threads when their queue was full: that is
            # face blurring's time, not decoding's
            waited = min(blur_s[1], stages.get("decode + infer", 0.0))
            stages["decode + infer"] = stages.get("decode + infer", 0.0) - waited
            stages["face blur"] = stages.get("face blur", 0.0) + waited
            stages["probe"] = stages.get("probe", 0.0) + (marks[0][1] - t0)
            out.append(JobTiming(path.name, size, video_s, end - t0, stages, blur_s[0]))
    finally:
        job_mod.PlaybackWriter = saved  # type: ignore[misc]
    return out


def run_worker(  # type: ignore[no-untyped-def]
    settings, slug: str, videos: list[Path], concurrency: int, *, preload: bool = True
) -> float:
    """Wall seconds for a real `egocart worker --concurrency N` to finish every video's job."""
    from worker.upload_to_ready import product_env

    _enqueue(settings, slug, videos)
    env = product_env(settings)
    env.update({"EGOCART_JOB_POLL_SECONDS": "0.2", "EGOCART_JOB_PRELOAD": "1" if preload else "0"})
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "backend.cli", "worker", "--exit-when-idle"]
    subprocess.run(
        [*cmd, "--concurrency", str(concurrency)],
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - t0
    from sqlalchemy import select

    from backend.db.session import session_scope
    from backend.jobs.models import Job

    with session_scope(settings.sqlalchemy_url, writes=False) as db:
        states = [j.state for j in db.execute(select(Job)).scalars()]
    if states.count("succeeded") != len(videos):
        raise click.ClickException(f"worker run at --concurrency {concurrency}: jobs {states}")
    return wall


def _warm_upload(root: Path, encoded):  # type: ignore[no-untyped-def]
    """The untimed first upload: the smallest input decoded and written again, because uploads
    dedupe by sha256 and the same bytes would not run a job."""
    small, size, _ = min(encoded, key=lambda e: e[0].stat().st_size)
    warm_path = root / "videos" / "warm-up.mp4"
    w, _, h = size.partition("x")
    return (warm_path, size, reencode(small, warm_path, (int(w), int(h)), 0.0))


def _upload_run(  # type: ignore[no-untyped-def]
    console, root: Path, data: Path, model_dir: Path, encoded, load: str, cpus: int, warm
) -> dict[str, Any]:
    """Upload -> ready through a real API and worker, idle or beside the hog."""
    from worker import upload_to_ready as utr

    settings, slug = _scratch(root, data, model_dir, f"data-upload-{load}")
    console.print(
        f"[bold]upload to ready, {load}[/]: {len(encoded)} uploads to a real API and worker "
        f"(load {_loadavg()})"
    )
    hog = (lambda: cpu_hog(cpus)) if load == "hog" else None
    rows = utr.run_through_api(settings, slug, encoded, warm, hog=hog)
    return {
        "uploads": [r.__dict__ | {"per_minute": r.per_minute} for r in rows],
        "by_size": {
            size: utr.summary([r for r in rows if r.size == size])
            for size in dict.fromkeys(r.size for r in rows)
        },
    }


def _upload_table(console, out: dict[str, Any], loads: list[str]) -> None:  # type: ignore[no-untyped-def]
    from rich.table import Table

    from worker import upload_to_ready as utr

    table = Table(title="upload to ready, real API and worker: seconds per video minute")
    for col in ("size", "run", *utr.PARTS, "total", "worst video", "× real time", "hog / idle"):
        table.add_column(col, justify="left" if col in ("size", "run") else "right")
    for size in out["idle"]["by_size"]:
        for load in loads:
            r = out[load]["by_size"][size]
            ratio = r["s_per_video_minute"] / out["idle"]["by_size"][size]["s_per_video_minute"]
            if load != "idle":
                r["hog_over_idle"] = ratio
            table.add_row(
                size,
                load,
                *[f"{r['parts_s_per_video_minute'][p]:.1f}" for p in utr.PARTS],
                f"{r['s_per_video_minute']:.1f}",
                f"{r['worst_s_per_video_minute']:.1f}",
                f"{r['realtime_factor']:.1f}",
                f"{ratio:.2f}",
            )
    console.print(table)


def _parse_sizes(text: str) -> list[tuple[int, int]]:
    out = []
    for part in text.split(","):
        w, _, h = part.strip().partition("x")
        if not (w.isdigit() and h.isdigit()):
            raise click.BadParameter(f"size {part!r} is not WIDTHxHEIGHT")
        out.append((int(w), int(h)))
    return out


def _summary(rows: list[JobTiming]) -> dict[str, Any]:
    minutes = sum(r.video_s for r in rows) / 60.0
    wall = sum(r.wall_s for r in rows)
    return {
        "video_minutes": minutes,
        "wall_s": wall,
        "wall_s_per_video_minute": wall / minutes,
        "realtime_factor": minutes * 60.0 / wall,
        "stages_s_per_video_minute": {
            s: sum(r.stages.get(s, 0.0) for r in rows) / minutes for s in STAGES
        },
        "blur_thread_s_per_video_minute": sum(r.blur_thread_s for r in rows) / minutes,
    }


def _loadavg() -> str:
    try:
        return Path("/proc/loadavg").read_text().strip()
    except OSError:
        return "unknown"


def _compare(name: str, text: str) -> Any:
    """A --compare-NAME/--no-compare-NAME flag, off by default."""
    flag = f"--compare-{name}/--no-compare-{name}"
    return click.option(flag, default=False, show_default=True, help=text)


@click.command("throughput")
@click.option(
    "--data",
    type=click.Path(path_type=Path, file_okay=False, exists=True),
    required=True,
    help="A demo-store folder (egocart demo-store generate), with sessions/*/video.mp4.",
)
@click.option(
    "--model",
    "model_dir",
    type=click.Path(path_type=Path, file_okay=False, exists=True),
    required=True,
    help="A trained model folder for that store.",
)
@click.option("--videos", "n_videos", default=2, show_default=True, help="Session videos used.")
@click.option("--sizes", default="320x240,1280x720,1920x1080", show_default=True)
@click.option("--seconds", default=0.0, show_default=True, help="Cut each video (0: whole).")
@click.option("--hog/--no-hog", default=True, show_default=True, help="Also run beside a CPU hog.")
@click.option(
    "--slots",
    default="",
    help="Also time real worker processes at these --concurrency values, e.g. 1,2.",
)
@_compare("preload", "With --slots, also run the workers with EGOCART_JOB_PRELOAD=0.")
@_compare("haar", "Also run each condition with the former Haar-cascade face detector.")
@_compare(
    "decode-ahead",
    "Also run each condition decoding in turns with the backbone (EGOCART_DECODE_AHEAD=0).",
)
@click.option(
    "--h264-ffmpeg",
    "h264_ffmpeg",
    type=click.Path(path_type=Path, dir_okay=False, exists=True),
    default=None,
    help="Re-encode the inputs as H.264 with this ffmpeg (libx264) instead of MPEG-4 (mp4v).",
)
@click.option(
    "--upload-to-ready/--no-upload-to-ready",
    default=True,
    show_default=True,
    help="Also upload the videos to a real API and worker and time upload -> ready.",
)
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
def bench_throughput(
    data: Path,
    model_dir: Path,
    n_videos: int,
    sizes: str,
    seconds: float,
    hog: bool,
    slots: str,
    compare_preload: bool,
    compare_haar: bool,
    compare_decode_ahead: bool,
    h264_ffmpeg: Path | None,
    upload_to_ready: bool,
    json_out: Path | None,
) -> None:
    """Localize-job wall time per video minute and per stage, idle and beside a CPU hog."""
    from rich.console import Console
    from rich.progress import track
    from rich.table import Table

    import worker.jobs.localize
    import worker.localize.pipeline  # noqa: F401  (imports are not what a job run measures)
    from worker.threads import usable_cpus

    console = Console(width=max(Console().width, 120))
    sources = sorted((data / "sessions").glob("*/video.mp4"))[:n_videos]
    if not sources:
        raise click.ClickException(f"{data} has no sessions/*/video.mp4")
    dims = _parse_sizes(sizes)
    cpus = usable_cpus()
    result: dict[str, Any] = {
        "cpus": cpus,
        "loadavg_start": _loadavg(),
        "videos": [str(s) for s in sources],
        "codec": "h264" if h264_ffmpeg is not None else "mp4v",
        "runs": {},
    }
    root = Path(tempfile.mkdtemp(prefix="egocart-throughput-"))
    try:
        encoded: list[tuple[Path, str, float]] = []
        jobs = [(s, d) for d in dims for s in sources]
        for i, (src, (w, h)) in enumerate(track(jobs, description="re-encoding", console=console)):
            dest = root / "videos" / f"{i:02d}-{w}x{h}.mp4"
            dest.parent.mkdir(parents=True, exist_ok=True)
            video_s = reencode(src, dest, (w, h), seconds)
            if h264_ffmpeg is not None:
                h264 = dest.with_name(f"{dest.stem}-h264.mp4")
                to_h264(h264_ffmpeg, dest, h264)
                dest.unlink()
                dest = h264
            encoded.append((dest, f"{w}x{h}", video_s))
        variants = [""] + (["haar"] if compare_haar else [])
        variants += ["in turns"] if compare_decode_ahead else []
        loads = ["idle"] + (["hog"] if hog else [])
        # run names: "idle", "hog", and per variant "idle, haar", "hog, in turns", ...
        runs = [
            (load, var, f"{load}, {var}" if var else load) for load in loads for var in variants
        ]
        # one untimed job first: the process's first job paid about 1 s more in its probe and
        # write stages (first database and Parquet use), which fell on the first condition only
        settings, slug = _scratch(root, data, model_dir, "data-warm-up")
        console.print(f"warm-up: 1 untimed job (load {_loadavg()})")
        run_jobs_in_process(settings, slug, [min(encoded, key=lambda e: e[0].stat().st_size)])
        uploads: dict[str, Any] = {}
        warm_upload = _warm_upload(root, encoded) if upload_to_ready else None
        for load, var, cond in runs:
            scratch = f"data-{cond.replace(', ', '-').replace(' ', '-')}"
            settings, slug = _scratch(root, data, model_dir, scratch)
            console.print(f"[bold]{cond}[/]: {len(encoded)} jobs (load {_loadavg()})")
            with _variant(var):
                if load == "hog":
                    with cpu_hog(cpus) as pids:
                        console.print(f"  CPU hog: {len(pids)} spinning processes")
                        rows = run_jobs_in_process(settings, slug, encoded)
                else:
                    rows = run_jobs_in_process(settings, slug, encoded)
            per_size = {
                size: _summary([r for r in rows if r.size == size])
                for size in dict.fromkeys(r.size for r in rows)
            }
            result["runs"][cond] = {
                "jobs": [r.__dict__ | {"per_minute": r.per_minute} for r in rows],
                "by_size": per_size,
                "loadavg_end": _loadavg(),
            }
            # each load's uploads right after its in-process runs (idle, then beside the hog), so
            # that the idle uploads never follow a hog run
            if upload_to_ready and var == variants[-1]:
                uploads[load] = _upload_run(
                    console, root, data, model_dir, encoded, load, cpus, warm_upload
                )
        table = Table(title="localize job: wall seconds per video minute (lower is better)")
        table.add_column("size")
        table.add_column("run")
        for s in STAGES:
            table.add_column(s, justify="right")
        table.add_column("total", justify="right")
        table.add_column("blur threads", justify="right")
        table.add_column("× real time", justify="right")
        table.add_column("hog / idle", justify="right")
        for size in result["runs"]["idle"]["by_size"]:
            for load, var, cond in runs:
                idle_run = f"idle, {var}" if var else "idle"
                idle = result["runs"][idle_run]["by_size"][size]
                r = result["runs"][cond]["by_size"][size]
                ratio = r["wall_s_per_video_minute"] / idle["wall_s_per_video_minute"]
                table.add_row(
                    size,
                    cond,
                    *[f"{r['stages_s_per_video_minute'][s]:.1f}" for s in STAGES],
                    f"{r['wall_s_per_video_minute']:.1f}",
                    f"{r['blur_thread_s_per_video_minute']:.1f}",
                    f"{r['realtime_factor']:.1f}",
                    f"{ratio:.2f}" if load != "idle" else "1.00",
                )
                if load != "idle":
                    r["hog_over_idle"] = ratio
        console.print(table)
        for var in variants[1:]:
            key = f"over_{var.replace(' ', '_')}"
            for size in result["runs"]["idle"]["by_size"]:
                for load in loads:
                    new = result["runs"][load]["by_size"][size]["wall_s_per_video_minute"]
                    old = result["runs"][f"{load}, {var}"]["by_size"][size][
                        "wall_s_per_video_minute"
                    ]
                    result["runs"][load]["by_size"][size][key] = new / old
                    console.print(f"{size} {load}: {VARIANTS[var]} {new / old:.2f}x")
        if upload_to_ready:
            result["upload_to_ready"] = uploads
            _upload_table(console, uploads, loads)
        slot_counts = [int(x) for x in slots.split(",") if x.strip()]
        if slot_counts:
            videos = [v for v, _, _ in encoded]
            minutes = sum(d for _, _, d in encoded) / 60.0
            walls: dict[str, float] = {}
            for n in slot_counts:
                for preload in (True, False) if compare_preload else (True,):
                    name = str(n) if preload else f"{n}, no preload"
                    settings, slug = _scratch(
                        root, data, model_dir, f"data-slots{n}-{'p' if preload else 'np'}"
                    )
                    walls[name] = run_worker(settings, slug, videos, n, preload=preload)
            base = walls[str(slot_counts[0])]
            st = Table(title=f"real worker processes, {len(videos)} jobs ({minutes:.1f} video min)")
            for col in ("--concurrency", "wall s", "video min / min", f"vs {slot_counts[0]} slot"):
                st.add_column(col, justify="right")
            for name, wall in walls.items():
                st.add_row(name, f"{wall:.1f}", f"{minutes * 60 / wall:.2f}", f"{base / wall:.2f}")
            console.print(st)
            result["slots"] = {
                name: {"wall_s": w, "throughput_vs_first": base / w} for name, w in walls.items()
            }
        result["loadavg_end"] = _loadavg()
        console.print(
            f"machine: {cpus} usable cores; load {result['loadavg_start']} -> "
            f"{result['loadavg_end']}"
        )
        if json_out:
            json_out.write_text(json.dumps(result, indent=2, default=str))
    finally:
        shutil.rmtree(root, ignore_errors=True)
