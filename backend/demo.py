"""`egocart demo`: prepare the demo store, its model and its data; every step is cached."""

from __future__ import annotations

import json
import logging
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime
from pathlib import Path

from sqlalchemy import func, select

from backend.accounts.models import Role
from backend.accounts.service import create_user, get_user_by_name
from backend.core.settings import Settings
from backend.db.migrate import upgrade
from backend.db.session import session_scope
from backend.modelversions.service import get_active_model_version
from backend.sessions.models import CartSession, SessionStatus
from backend.stores.service import register_store_dir
from backend.videos.service import accept_local_file

log = logging.getLogger("egocart.demo")

DEMO_STORE = "demo"
DEMO_ACCOUNTS: list[tuple[str, str, str]] = [
    ("admin", "demo-admin-pass", Role.admin.value),
    ("manager", "demo-manager-pass", Role.manager.value),
    ("analyst", "demo-analyst-pass", Role.analyst.value),
    ("uploader", "demo-uploader-pass", Role.uploader.value),
]
SIMULATED_SESSIONS = 300


def _egocart(*args: str) -> None:
    cmd = [sys.executable, "-m", "backend.cli", *args]
    log.info("running: egocart %s", " ".join(args))
    subprocess.run(cmd, check=True)


DEMO_STEPS = 6


@contextmanager
def step(n: int, what: str) -> Iterator[None]:
    """One progress line when a step starts and one when it ends, with its duration."""
    t0 = time.monotonic()
    print(f"[demo {n}/{DEMO_STEPS}] {what} ...", flush=True)
    yield
    print(f"[demo {n}/{DEMO_STEPS}] {what}: done in {time.monotonic() - t0:.1f} s", flush=True)


def demo_store_dir(settings: Settings) -> Path:
    return settings.data_dir / "demo-store"


def prepare_demo(settings: Settings, *, preset: str = "demo", seed: int = 7) -> None:
    """Make the app ready to show: store, model, localized and simulated sessions, accounts."""
    with step(1, "database schema"):
        settings.ensure_dirs()
        upgrade(settings.sqlalchemy_url)
    store_dir = demo_store_dir(settings)
    manifest = store_dir / "manifest.json"
    before = manifest.read_bytes() if manifest.is_file() else None
    if before is None and store_dir.exists():
        shutil.rmtree(store_dir)
    with step(2, "demo store (rendered once, a few minutes; cached afterwards)"):
        # A no-op when the store is there from this generator version; regenerated otherwise.
        _egocart(
            "demo-store",
            "generate",
            "--out",
            str(store_dir),
            "--preset",
            preset,
            "--seed",
            str(seed),
            "--no-mapping-videos",  # the demo does not need them (about 10x the training frames)
            # nor the test splits (37 % of the frames; `egocart bench localization` says how to
            # add them, and a store that has them is still current here)
            "--no-test-splits",
            "--if-stale",
        )
    regenerated = manifest.read_bytes() != before
    url = settings.sqlalchemy_url
    with session_scope(url) as db:
        register_store_dir(db, source_dir=store_dir, stores_root=settings.stores_dir)
        has_model = get_active_model_version(db, store_id=DEMO_STORE) is not None
    with step(3, "localization model (trained once; cached afterwards)"):
        if regenerated or not has_model:
            _egocart("train", "--store", DEMO_STORE, "--data", str(store_dir))
    with step(4, "demo session videos queued for localization"):
        register_demo_sessions(settings, store_dir)
    with step(5, "a week of simulated shoppers"):
        register_simulated_sessions(settings, store_dir, seed=seed)
    with step(6, "demo accounts"):
        ensure_demo_accounts(settings)


def register_demo_sessions(settings: Settings, store_dir: Path) -> None:
    """Queue the demo session videos for localization and load their ground truth."""
    url = settings.sqlalchemy_url
    for sess_dir in sorted((store_dir / "sessions").glob("*")):
        meta = json.loads((sess_dir / "meta.json").read_text())
        start = datetime.fromisoformat(meta["start_ts"].replace("Z", "+00:00"))
        with session_scope(url) as db:
            accept_local_file(
                db,
                settings=settings,
                path=sess_dir / "video.mp4",
                store_id=DEMO_STORE,
                recorded_at=start,
            )
        gt_id = f"gt-{meta['session_id']}"
        dest = settings.trajectories_dir / f"{gt_id}.parquet"
        with session_scope(url) as db:
            if db.get(CartSession, gt_id) is not None:
                continue
            _copy_with_session_id(sess_dir / "trajectory.parquet", dest, gt_id)
            db.add(
                CartSession(
                    id=gt_id,
                    store_id=DEMO_STORE,
                    source="ground_truth",
                    status=SessionStatus.written.value,
                    start_ts=start,
                    duration_s=float(meta.get("duration_s", 0.0)),
                    frames=int(meta["frame_count"]),  # meta.json as worker.sim.generate writes it
                    trajectory_path=str(dest.relative_to(settings.data_dir)),
                    summary={
                        "from": "demo store ground truth",
                        "video_session": meta["session_id"],
                    },
                )
            )


def _copy_with_session_id(src: Path, dest: Path, session_id: str) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from backend.domain.trajectory import write_parquet_atomic

    table = pq.read_table(src)
    table = table.set_column(
        table.schema.get_field_index("session_id"),
        "session_id",
        pa.array([session_id] * table.num_rows),
    )
    write_parquet_atomic(table, dest)


def register_simulated_sessions(settings: Settings, store_dir: Path, *, seed: int) -> None:
    """A week of simulated shoppers (source 'simulated') so the dashboards have data."""
    url = settings.sqlalchemy_url
    with session_scope(url) as db:
        n = db.execute(
            select(func.count()).select_from(CartSession).where(CartSession.source == "simulated")
        ).scalar_one()
    if n > 0:
        return
    out = settings.trajectories_dir / "simulated"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "worker.demodata",
            "--store",
            str(store_dir / "store.json"),
            "--out",
            str(out),
            "--n",
            str(SIMULATED_SESSIONS),
            "--seed",
            str(seed),
        ],
        check=True,
    )
    manifest = json.loads((out / "manifest.json").read_text())
    with session_scope(url) as db:
        for s in manifest["sessions"]:
            db.add(
                CartSession(
                    id=s["session_id"],
                    store_id=DEMO_STORE,
                    source="simulated",
                    status=SessionStatus.written.value,
                    start_ts=datetime.fromisoformat(s["start_ts"].replace("Z", "+00:00")),
                    duration_s=s["duration_s"],
                    frames=s["frames"],
                    distance_m=s.get("distance_m"),
                    trajectory_path=str((out / s["file"]).relative_to(settings.data_dir)),
                    summary={"simulated": True},
                )
            )


def ensure_demo_accounts(settings: Settings) -> None:
    """Create the demo accounts that `make demo` prints."""
    with session_scope(settings.sqlalchemy_url) as db:
        for username, password, role in DEMO_ACCOUNTS:
            if get_user_by_name(db, username) is None:
                create_user(db, username=username, password=password, role=Role(role))
