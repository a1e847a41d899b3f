"""A store owner's mapping video becomes training labels without any pose file.

The video is rendered along a trip from the entrance (10 fps, 320x240, depth PNGs beside it); its
ground truth goes to a folder the product is never given, and every read of a pose file fails the
test. The labels are then scored against that hidden ground truth.
"""

from __future__ import annotations

import builtins
import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from backend.cli import main
from worker.sim import geometry
from worker.sim.store import build_demo_store

POSE_FILES = ("train_set.txt", "test_set.txt", "frames.parquet", "trajectory", ".npz")


CHILD_GUARD = f"""
import sys

POSE_FILES = {POSE_FILES!r}


def _no_pose_reads(event, args):
    if event == "open" and args and isinstance(args[0], (str, bytes)):
        name = args[0].decode() if isinstance(args[0], bytes) else args[0]
        mode = args[1] if len(args) > 1 and isinstance(args[1], str) else "r"
        if "r" in mode and any(p in name for p in POSE_FILES):
            raise AssertionError(f"a mapping process read a pose file: {{name}}")


sys.addaudithook(_no_pose_reads)
"""


def _guard_pose_reads(monkeypatch: pytest.MonkeyPatch, tmp: Path | None = None) -> None:
    """Every read of a pose file fails: in this process (open and Parquet replaced) and, with
    ``tmp``, in every Python process it starts (the map job's segment processes), by an audit
    hook that a ``sitecustomize`` on their PYTHONPATH installs."""
    if tmp is not None:
        site = tmp / "guard-site"
        site.mkdir(parents=True, exist_ok=True)
        (site / "sitecustomize.py").write_text(CHILD_GUARD)
        old = os.environ.get("PYTHONPATH", "")
        monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (str(site), old) if p))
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
        _guard_pose_reads(m, tmp_path)
        # segments of 60 keyframes: several, so the two cores map them side by side (each in
        # its own process, guarded too)
        res = runner.invoke(
            main,
            ["map", "--store", "demo", "--store-json", str(store / "store.json"),
             "--out", str(placement), "--work", str(tmp_path / "work"), "--threads", "2",
             "--max-segment", "60", str(video)],
        )  # fmt: skip
        assert res.exit_code == 0, res.output + repr(res.exception)
        assert len(list((tmp_path / "work" / "sfm").iterdir())) >= 2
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


def test_the_pose_guard_reaches_the_processes_a_job_starts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The guard above is not blind to the segment processes: a spawned Python that opens a
    pose file fails, one that opens another file does not."""
    import subprocess
    import sys

    (tmp_path / "train_set.txt").write_text("x")
    (tmp_path / "frame.png").write_text("x")
    with monkeypatch.context() as m:
        _guard_pose_reads(m, tmp_path)
        env = dict(os.environ)
    code = "import sys; open(sys.argv[1]).read()"
    bad = subprocess.run([sys.executable, "-c", code, str(tmp_path / "train_set.txt")], env=env,
                         capture_output=True, text=True)  # fmt: skip
    good = subprocess.run([sys.executable, "-c", code, str(tmp_path / "frame.png")], env=env,
                          capture_output=True, text=True)  # fmt: skip
    assert bad.returncode != 0 and "read a pose file" in bad.stderr
    assert good.returncode == 0, good.stderr


@pytest.mark.slow
def test_two_cores_map_segments_side_by_side_with_the_same_result(
    mapping_dir: tuple[Path, Path], tmp_path: Path
) -> None:
    """A map job given two cores reconstructs two segments at once (each its own process, one
    COLMAP thread): the pieces and their placements are exactly those of one core."""
    from worker.mapping.pipeline import map_runs

    store, _hidden = mapping_dir
    spec = build_demo_store()
    video = store / "mapping" / "trip-00.mp4"
    one = map_runs(spec, [video], tmp_path / "one", max_segment=60, threads=1)
    two = map_runs(spec, [video], tmp_path / "two", max_segment=60, threads=2)
    assert len(list((tmp_path / "two" / "sfm").iterdir())) >= 2  # segments to share out
    for key in ("runs", "unplaced_spans"):
        assert [{k: v for k, v in r.items() if k != "video"} for r in one[key]] == [
            {k: v for k, v in r.items() if k != "video"} for r in two[key]
        ]
    assert json.dumps(one["pieces"], sort_keys=True) == json.dumps(two["pieces"], sort_keys=True)
