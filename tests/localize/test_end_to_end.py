"""A tiny store end to end: generate it, train its model, localize one of its session videos
(store and model shared with the other tests that need them)."""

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
from tests.browser.stack import demo_model_dir, demo_store_dir
from worker.localize.geometry import inside_obstacle


@pytest.mark.slow
def test_trained_tiny_model_localizes_a_session_video(tmp_path: Path) -> None:
    # The tiny store and its model (`egocart train` on it) are generated once and shared with
    # the crash, bench and browser tests (tests/browser/stack.py caches both by code version).
    tiny_store = demo_store_dir()
    model = demo_model_dir(tiny_store)
    assert model is not None, "`egocart train` failed on the tiny store"
    metrics = json.loads((model / "metrics.json").read_text())
    assert metrics["val"]["posenet"]["pos_mean_m"] is not None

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
