"""A tiny store end to end: generate it, train its model, localize one of its session videos."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from backend.cli import main
from backend.domain.spec import StoreSpec
from backend.domain.trajectory import POINT_SCHEMA
from worker.localize.geometry import inside_obstacle


@pytest.fixture(scope="module")
def tiny_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tiny-store")
    res = CliRunner().invoke(
        main, ["demo-store", "generate", "--out", str(out), "--seed", "3", "--preset", "tiny"]
    )
    assert res.exit_code == 0, res.output
    return out


@pytest.mark.slow
def test_trained_tiny_model_localizes_a_session_video(tiny_store: Path, tmp_path: Path) -> None:
    model = tmp_path / "model"
    res = CliRunner().invoke(
        main,
        [
            "train",
            "--store",
            "tiny",
            "--data",
            str(tiny_store),
            "--out",
            str(model),
            "--epochs",
            "10",
            "--augment",
            "1",
            "--max-frames",
            "900",
            "--no-register",
        ],
    )
    assert res.exit_code == 0, res.output
    metrics = json.loads((model / "metrics.json").read_text())
    assert metrics["val"]["posenet"]["pos_mean_m"] is not None
    # The tiny store needs more than the 10 requested epochs to reach min_steps; the file says
    # how many ran.
    assert metrics["epochs_configured"] == 10
    per_epoch = -(-metrics["train_rows"] // 256)
    assert metrics["epochs"] > 10 and metrics["epochs"] * per_epoch >= 1500

    session = sorted(p for p in (tiny_store / "sessions").iterdir() if p.is_dir())[0]
    video = next(session / n for n in ("video.mp4", "video.webm") if (session / n).exists())
    out = tmp_path / "track.parquet"
    res = CliRunner().invoke(
        main, ["localize", str(video), "--model", str(model), "--out", str(out)]
    )
    assert res.exit_code == 0, res.output

    got = pq.read_table(out)
    assert got.schema.names == POINT_SCHEMA.names
    assert got.num_rows > 10
    fi = got.column("frame_index").to_numpy()
    assert (np.diff(fi) > 0).all()
    truth = pq.read_table(session / "trajectory.parquet").to_pandas()
    t = got.column("t").to_numpy()
    gi = np.clip(np.searchsorted(truth["t"].to_numpy(), t), 0, len(truth) - 1)
    gxy = truth[["x", "y"]].to_numpy()[gi]
    xy = np.stack([got.column("x").to_numpy(), got.column("y").to_numpy()], 1)
    store = StoreSpec.load(model / "store.json")
    assert not inside_obstacle(store, xy).any()
    # The tiny preset maps only a corner of the store; judge the frames inside the mapped area.
    mapped = np.loadtxt(tiny_store / "train_set" / "train_set.txt", usecols=(2, 3))
    near = np.min(np.linalg.norm(gxy[:, None, :] - mapped[None], axis=2), axis=1) < 1.0
    assert near.sum() > 20
    err = np.linalg.norm(xy - gxy, axis=1)[near]
    assert float(np.median(err)) < 3.0, float(np.median(err))
