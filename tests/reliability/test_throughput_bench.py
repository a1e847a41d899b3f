"""`egocart bench throughput` times the real localize job per stage, idle and beside a CPU hog."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.browser.stack import demo_model_dir, demo_store_dir
from tests.conftest import REPO

pytestmark = pytest.mark.slow


def test_throughput_bench_on_the_tiny_store(tmp_path: Path) -> None:
    store_dir = demo_store_dir()
    model_dir = demo_model_dir(store_dir)
    assert model_dir is not None, "the tiny store's model failed to train"
    out = tmp_path / "throughput.json"
    env = {**os.environ, "EGOCART_DATA_DIR": str(tmp_path / "data"), "COLUMNS": "160"}
    env["TMPDIR"] = str(tmp_path)
    run = subprocess.run(
        [
            *(sys.executable, "-m", "backend.cli", "bench", "throughput"),
            *("--data", str(store_dir), "--model", str(model_dir), "--videos", "1"),
            *("--sizes", "1280x720", "--seconds", "3", "--slots", "2", "--compare-haar"),
            *("--compare-preload", "--compare-decode-ahead"),
            *("--json", str(out)),
        ],
        env=env,
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert "hog / idle" in run.stdout and "--concurrency" in run.stdout, run.stdout
    result = json.loads(out.read_text())
    assert set(result["runs"]) == {
        *("idle", "hog", "idle, haar", "hog, haar", "idle, in turns", "hog, in turns")
    }
    assert "BlazeFace / Haar job time" in run.stdout
    assert "decode ahead / in turns job time" in run.stdout
    for cond in result["runs"]:
        by_size = result["runs"][cond]["by_size"]
        assert set(by_size) == {"1280x720"}
        for size in by_size.values():
            assert size["realtime_factor"] > 0
            stages = size["stages_s_per_video_minute"]
            assert stages["decode + infer"] > 0 and stages["face blur"] >= 0
            assert size["blur_thread_s_per_video_minute"] > 0, "faces were looked for"
            # the stages cover the job: their sum is its wall time
            assert sum(stages.values()) == pytest.approx(size["wall_s_per_video_minute"], rel=0.02)
        for job in result["runs"][cond]["jobs"]:
            assert job["video_s"] == pytest.approx(3.0, abs=0.3)
    assert result["runs"]["hog"]["by_size"]["1280x720"]["hog_over_idle"] > 0
    assert result["runs"]["idle"]["by_size"]["1280x720"]["over_haar"] > 0
    assert result["runs"]["hog"]["by_size"]["1280x720"]["over_in_turns"] > 0
    # upload -> ready through a real API and worker: every upload became a ready session, and
    # its parts (upload, waiting for the worker, job, ingest) add up to what the user waited
    assert "upload to ready" in run.stdout, run.stdout
    for load in ("idle", "hog"):
        uploads = result["upload_to_ready"][load]["uploads"]
        assert [u["status"] for u in uploads] == ["ready"], uploads
        for u in uploads:
            assert all(v >= 0 for v in u["parts"].values()), u
            assert sum(u["parts"].values()) == pytest.approx(u["total_s"], abs=0.05)
            assert u["parts"]["job"] > 0 and u["parts"]["upload"] > 0
    assert result["upload_to_ready"]["hog"]["by_size"]["1280x720"]["hog_over_idle"] > 0
    assert set(result["slots"]) == {"2", "2, no preload"}
    assert all(s["wall_s"] > 0 for s in result["slots"].values())
    # the bench cleans up after itself: no scratch data dir, no hog left spinning
    assert not list(tmp_path.glob("egocart-throughput-*"))
