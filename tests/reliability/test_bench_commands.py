"""The benchmark commands an engineer runs by hand keep working: short runs on the tiny store.

`egocart bench load` drives dashboard users and uploads against its own API on a copy of the
data dir (the real data must stay untouched); `egocart bench localization` prints the thesis-style
table per condition and the session dwell errors, and writes the same figures as JSON.
"""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from tests.browser.stack import (
    STORE_ID,
    demo_model_dir,
    demo_store_dir,
    prepare_data_dir,
)
from tests.conftest import REPO, settings_env

pytestmark = pytest.mark.slow


def _egocart(
    env: dict[str, str], *args: str, timeout: float = 600
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "backend.cli", *args],
        env={**env, "COLUMNS": "160"},
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _count(db: Path, table: str) -> int:
    con = sqlite3.connect(db)
    try:
        return int(con.execute(f"SELECT count(*) FROM {table}").fetchone()[0])
    finally:
        con.close()


def test_load_bench_reports_every_endpoint_and_leaves_the_data_alone(tmp_path: Path) -> None:
    store_dir = demo_store_dir()
    settings = prepare_data_dir(tmp_path / "data", store_dir, simulated=20)
    video = next((store_dir / "sessions").glob("*/video.mp4"))
    db = settings.data_dir / "egocart.db"
    videos_before = _count(db, "videos")

    run = _egocart(
        settings_env(settings),
        "bench",
        "load",
        "--users",
        "4",
        "--uploads",
        "1",
        "--duration",
        "12",
        "--store",
        STORE_ID,
        "--video",
        str(video),
    )
    assert run.returncode == 0, run.stdout + run.stderr
    out = run.stdout
    for endpoint in ("dwell", "heatmap", "transitions", "occupancy", "stops", "upload"):
        assert f" {endpoint} " in out, out
    assert "errors: 0;" in out, out
    assert "API memory (RSS, MiB) by fifth of the run" in out
    # Uploads went to the bench's own copy: this data dir has the videos it had before.
    assert _count(db, "videos") == videos_before


def test_localization_bench_prints_the_table_and_writes_json(tmp_path: Path) -> None:
    store_dir = demo_store_dir()
    model_dir = demo_model_dir(store_dir)
    assert model_dir is not None, "the tiny store's model failed to train"
    out_json = tmp_path / "bench.json"
    env = {**os.environ, "EGOCART_DATA_DIR": str(tmp_path / "data")}
    run = _egocart(
        env,
        "bench",
        "localization",
        "--data",
        str(store_dir),
        "--model",
        str(model_dir),
        "--json",
        str(out_json),
    )
    assert run.returncode == 0, run.stdout + run.stderr
    for method in ("oracle", "1-NN", "temporal", "PoseNet", "zone classifier", "smoother"):
        assert method in run.stdout, run.stdout
    result = json.loads(out_json.read_text())
    nominal = result["conditions"]["nominal"]
    methods = {r["method"]: r for r in nominal["rows"]}
    smoother = next(r for name, r in methods.items() if "smoother" in name)
    assert 0 <= smoother["pos_mean_m"] < 10
    assert 0 <= smoother["zone_acc_pct"] <= 100
    sessions = result["sessions"]
    assert sessions["sessions"], "the tiny store's session is evaluated"
    assert all(0 <= s["dwell_error_pct"] <= 200 for s in sessions["sessions"])
    assert sessions["end_to_end_fps"] > 0
