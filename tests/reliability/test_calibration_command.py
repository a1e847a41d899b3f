"""The reliability diagram is computed by a command, on the tiny store's held-out runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from PIL import Image

from tests.browser.stack import demo_model_dir, demo_store_dir
from tests.conftest import REPO

pytestmark = pytest.mark.slow


def test_calibration_bench_reports_ece_and_draws_the_diagram(tmp_path: Path) -> None:
    store_dir = demo_store_dir()
    model_dir = demo_model_dir(store_dir)
    assert model_dir is not None, "the tiny store's model failed to train"
    png, out = tmp_path / "reliability.png", tmp_path / "calibration.json"
    args = ["bench", "calibration", "--data", str(store_dir), "--model", str(model_dir)]
    args += ["--png", str(png), "--json", str(out), "--sessions", "1"]
    run = subprocess.run(
        [sys.executable, "-m", "backend.cli", *args],
        env={**os.environ, "COLUMNS": "120", "EGOCART_DATA_DIR": str(tmp_path / "data")},
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert "ECE raw" in run.stdout and "calibrated" in run.stdout
    result = json.loads(out.read_text())
    assert result["frames"] > 50
    assert 0 <= result["ece_calibrated"] <= 1 and 0 <= result["ece_raw"] <= 1
    assert sum(b["n"] for b in result["bins_calibrated"]) == result["frames"]
    img = Image.open(png)
    assert img.size == (560, 560) and len(img.getcolors(1 << 16) or []) > 3
