"""A store owner's mapping video becomes training labels without any pose file.

The video is rendered along a trip from the entrance (10 fps, 320x240, depth PNGs beside it); its
ground truth goes to a folder the product is never given, and every read of a pose file fails the
test. The labels are then scored against that hidden ground truth.
"""

from __future__ import annotations

import builtins
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from backend.cli import main
from worker.sim import geometry
from worker.sim.store import build_demo_store

POSE_FILES = ("train_set.txt", "test_set.txt", "frames.parquet", "trajectory", ".npz")


def _guard_pose_reads(monkeypatch: pytest.MonkeyPatch) -> None:
    real_open = io.open

    def guarded(file: Any, mode: str = "r", *a: Any, **k: Any) -> Any:
        name = str(file)
        if "r" in mode and any(p in name for p in POSE_FILES):
            raise AssertionError(f"the map job read a pose file: {name}")
        return real_open(file, mode, *a, **k)

    monkeypatch.setattr(builtins, "open", guarded)
    monkeypatch.setattr(io, "open", guarded)
    import pyarrow.parquet as pq

    def no_parquet(*a: Any, **k: Any) -> Any:
        raise AssertionError(f"the map job read a Parquet file: {a[:1]}")

    monkeypatch.setattr(pq, "read_table", no_parquet)


def _errors(doc: dict[str, Any], hidden: Path) -> dict[str, float]:
    from worker.mapping.labels import frame_poses

    fp = frame_poses(doc, "trip-00")
    g = np.load(hidden / "trip-00.npz")
    n = min(len(fp["valid"]), len(g["x"]))
    ok = fp["valid"][:n]
    e = np.hypot(fp["x"][:n][ok] - g["x"][:n][ok], fp["y"][:n][ok] - g["y"][:n][ok])
    a = (fp["u"][:n][ok] + 1j * fp["v"][:n][ok]) / (g["u"][:n][ok] + 1j * g["v"][:n][ok])
    he = np.degrees(np.abs(np.angle(a)))
    return {
        "labelled": float(ok.mean()),
        "pos_mean": float(e.mean()),
        "pos_p90": float(np.percentile(e, 90)),
        "head_mean": float(he.mean()),
    }


@pytest.mark.slow
def test_mapping_video_becomes_labels_without_poses(
    mapping_dir: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    store, hidden = mapping_dir
    placement = tmp_path / "placement.json"
    video = store / "mapping" / "trip-00.mp4"
    runner = CliRunner()
    with monkeypatch.context() as m:
        _guard_pose_reads(m)
        res = runner.invoke(
            main,
            ["map", "--store", "demo", "--store-json", str(store / "store.json"),
             "--out", str(placement), "--work", str(tmp_path / "work"), str(video)],
        )  # fmt: skip
        assert res.exit_code == 0, res.output + repr(res.exception)
        summary = json.loads(res.stdout.strip().splitlines()[-1])
        assert summary["placed"] >= 1
        # each piece left for the admin is named with the command that places it, on one line
        for p in json.loads(placement.read_text())["pieces"]:
            if p["status"] != "placed":
                assert f"--piece {p['id']} --pair FRAME:X:Y ..." in res.output, res.output
        out = tmp_path / "labels"
        res = runner.invoke(
            main,
            ["map", "accept", "--placement", str(placement), "--out", str(out),
             "--store-json", str(store / "store.json")],
        )  # fmt: skip
        assert res.exit_code == 0, res.output + repr(res.exception)
    doc = json.loads(placement.read_text())
    err = _errors(doc, hidden)
    print(
        f"\nmap labels vs hidden ground truth: {json.dumps({k: round(v, 3) for k, v in err.items()})}"
    )
    assert err["labelled"] >= 0.5
    assert err["pos_mean"] <= 0.3
    assert err["head_mean"] <= 3.0
    # the accepted split is what `egocart train --data` reads, zones from the store's zone map
    from worker.localize.dataset import find_split, load_egocart_split

    spec = build_demo_store()
    frames = load_egocart_split(find_split(out, "train_set"), len(spec.zones))
    assert len(frames) >= 20
    assert all(p.exists() for p in frames.paths)
    truth_zone = geometry.zone_of(spec, frames.xy[:, 0], frames.xy[:, 1])
    assert (frames.zone == truth_zone).all()
    assert not geometry.blocked(spec, frames.xy[:, 0], frames.xy[:, 1]).any()


def test_map_rejects_a_file_that_is_not_a_video(tmp_path: Path) -> None:
    spec = build_demo_store()
    spec.dump(tmp_path / "store.json")
    bad = tmp_path / "notes.mp4"
    bad.write_bytes(b"not a video at all")
    res = CliRunner().invoke(
        main,
        ["map", "--store", "demo", "--store-json", str(tmp_path / "store.json"),
         "--out", str(tmp_path / "p.json"), str(bad)],
    )  # fmt: skip
    assert res.exit_code != 0
    assert "notes.mp4" in res.output and "decoded" in res.output
    assert not (tmp_path / "p.json").exists()
