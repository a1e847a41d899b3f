"""Generating the tiny store writes every file the rest of the product reads, deterministically."""

from __future__ import annotations

import hashlib
import itertools
import json
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest

from backend.domain.spec import StoreSpec
from backend.domain.trajectory import POINT_SCHEMA
from worker.sim import geometry
from worker.sim.generate import generate, generate_sessions
from worker.sim.render import Renderer
from worker.sim.store import aisle_centre_x, build_demo_store, zone_for_aisle


def _split_files(root: Path) -> list[Path]:
    return [root / "train_set" / "train_set.txt", root / "test_set" / "test_set.txt"] + [
        root / "test_conditions" / n / "test_set.txt"
        for n in ("lighting", "occluders", "rearranged")
    ]


def test_store_json_and_images(tiny_store: Path) -> None:
    spec = StoreSpec.load(tiny_store / "store.json")
    assert spec.slug == "demo"
    assert [z.id for z in spec.zones] == list(range(16))
    assert spec.width_m * spec.height_m == pytest.approx(782.0)
    assert sum(1 for z in spec.zones if z.name.startswith("Aisle")) == 14
    for ref in (spec.floorplan, spec.zones_image):
        assert ref is not None
        img = cv2.imread(str(tiny_store / ref.file))
        assert img.shape[:2] == (ref.height_px, ref.width_px)
    # the zone map's pixel at a zone's interior point has that zone's colour (through pixel_to_metre)
    zref = spec.zones_image
    assert zref is not None
    a = np.array(zref.pixel_to_metre)
    zimg = cv2.imread(str(tiny_store / zref.file))[..., ::-1]
    grid = geometry.Grid.for_spec(spec, 0.5)
    gx, gy = grid.centres()
    zid, free = geometry.zone_grid(spec, 0.5), ~geometry.occupancy_grid(spec, 0.5, margin_m=0.3)
    for z in spec.zones:
        pick = np.flatnonzero((zid == z.id) & free)
        assert len(pick) > 0
        x, y = gx.ravel()[pick[len(pick) // 2]], gy.ravel()[pick[len(pick) // 2]]
        col, row = np.linalg.solve(a[:, :2], np.array([x, y]) - a[:, 2])
        assert tuple(zimg[round(row), round(col)]) == tuple(
            int(z.color[i : i + 2], 16) for i in (1, 3, 5)
        )


def test_egocart_label_files_parse(tiny_store: Path) -> None:
    spec = StoreSpec.load(tiny_store / "store.json")
    for txt in _split_files(tiny_store):
        lines = txt.read_text().splitlines()
        assert len(lines) > 50
        for line in lines:
            cols = line.split()
            assert len(cols) == 7
            x, y, u, v = map(float, cols[2:6])
            assert np.hypot(u, v) == pytest.approx(1.0, abs=1e-6)
            assert int(cols[6]) == int(geometry.zone_of(spec, np.array([x]), np.array([y]))[0])
            assert not geometry.blocked(spec, np.array([x]), np.array([y]), 0.2)[0]
        for line in lines[:: max(1, len(lines) // 5)]:
            rgb_file, depth_file = line.split()[:2]
            rgb = cv2.imread(str(txt.parent / rgb_file))
            depth = cv2.imread(str(txt.parent / depth_file), cv2.IMREAD_UNCHANGED)
            assert rgb.shape == (120, 160, 3)
            assert depth.dtype == np.uint16 and depth.shape == (120, 160)
            assert depth.min() > 300 and depth.max() < 40000  # millimetres


def test_depth_png_is_the_rendered_depth_in_mm(tiny_store: Path) -> None:
    spec = StoreSpec.load(tiny_store / "store.json")
    line = (tiny_store / "test_set" / "test_set.txt").read_text().splitlines()[10].split()
    x, y, u, v = map(float, line[2:6])
    _rgb, depth = Renderer(spec, 160, 120, seed=7).render(x, y, u, v)
    png = cv2.imread(str(tiny_store / "test_set" / line[1]), cv2.IMREAD_UNCHANGED)
    # labels are printed with 6 decimals, so the re-rendered depth differs by well under 1 cm
    assert np.median(np.abs(png.astype(float) - depth * 1000)) < 5


def test_frames_parquet_orders_continuous_runs(tiny_store: Path) -> None:
    frames = pq.read_table(tiny_store / "train_set" / "frames.parquet").to_pandas()
    lines = (tiny_store / "train_set" / "train_set.txt").read_text().splitlines()
    assert len(frames) == len(lines)
    assert list(frames["rgb"]) == [ln.split()[0] for ln in lines]
    for _rid, run in frames.groupby("run_id"):
        assert list(run["frame_in_run"]) == list(range(len(run)))
        step = np.hypot(np.diff(run["x"]), np.diff(run["y"]))
        assert step.max() < 1.5  # consecutive frames of one run are close: one continuous drive


def test_conditions_share_poses_but_not_pixels(tiny_store: Path) -> None:
    nominal = (tiny_store / "test_set" / "test_set.txt").read_text().splitlines()
    for name in ("lighting", "occluders", "rearranged"):
        cond = (tiny_store / "test_conditions" / name / "test_set.txt").read_text().splitlines()
        assert [ln.split()[2:] for ln in cond] == [ln.split()[2:] for ln in nominal]
        changed = []
        for ln in nominal[::3]:
            rgb = ln.split()[0]
            a = cv2.imread(str(tiny_store / "test_set" / rgb)).astype(float)
            b = cv2.imread(str(tiny_store / "test_conditions" / name / rgb)).astype(float)
            changed.append(np.mean(np.abs(a - b)) > 1.0)
        # lighting changes every frame; figures and moved products only show in some views
        assert np.mean(changed) >= {"lighting": 0.95, "occluders": 0.5, "rearranged": 0.3}[name], (
            name
        )


def test_session_outputs(tiny_store: Path) -> None:
    spec = StoreSpec.load(tiny_store / "store.json")
    sessions = sorted((tiny_store / "sessions").iterdir())
    assert sessions
    for sdir in sessions:
        meta = json.loads((sdir / "meta.json").read_text())
        table = pq.read_table(sdir / "trajectory.parquet")
        assert table.schema.equals(POINT_SCHEMA)
        df = table.to_pandas()
        assert len(df) == meta["frame_count"]
        assert set(df["source"]) == {"ground_truth"}
        assert list(df["frame_index"]) == list(range(len(df)))
        for video in ("video.mp4", "video.webm"):
            cap = cv2.VideoCapture(str(sdir / video))
            n = 0
            while True:
                ok, frame = cap.read()
                if not ok:
                    break
                assert frame.shape == (meta["height"], meta["width"], 3)
                n += 1
            assert n == meta["frame_count"], video
        # a shopper never drives through a shelf and never faster than 1.3 m/s
        assert not geometry.blocked(spec, df["x"].to_numpy(), df["y"].to_numpy(), 0.2).any()
        step = np.hypot(np.diff(df["x"]), np.diff(df["y"])) * meta["fps"]
        assert step.max() < 1.35
        # enters at the entrance, leaves through the checkout to the exit
        assert (
            np.hypot(df["x"].iloc[0] - spec.entrance[0], df["y"].iloc[0] - spec.entrance[1]) < 0.3
        )
        assert np.hypot(df["x"].iloc[-1] - spec.exit[0], df["y"].iloc[-1] - spec.exit[1]) < 0.5
        dwell = json.loads((sdir / "dwell.json").read_text())
        assert sum(z["seconds"] for z in dwell["zones"]) == pytest.approx(
            meta["duration_s"], abs=0.01
        )
        visits = json.loads((sdir / "visits.json").read_text())
        assert visits[0]["zone_id"] == 0 and visits[-1]["zone_id"] == 0
        assert all(a["exit_t"] == b["enter_t"] for a, b in itertools.pairwise(visits))
        csv_lines = (sdir / "trajectory.csv").read_text().splitlines()
        assert len(csv_lines) == len(df) + 1


def _digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_same_seed_same_bytes(tiny_store: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    generate(again, seed=7, preset="tiny")
    assert _digest(again) == _digest(tiny_store)


def test_more_sessions_are_new_shoppers_in_the_same_store(tiny_store: Path, tmp_path: Path) -> None:
    out = tmp_path / "more"
    metas = generate_sessions(out, seed=7, preset="tiny", first=100, count=1, workers=1)
    assert [m["session_id"] for m in metas] == ["gt-7-100"]
    assert (out / "store.json").read_bytes() == (tiny_store / "store.json").read_bytes()
    new = pq.read_table(out / "sessions" / "gt-7-100" / "trajectory.parquet").to_pandas()
    own = pq.read_table(tiny_store / "sessions" / "gt-7-000" / "trajectory.parquet").to_pandas()
    assert len(new) == metas[0]["frame_count"]
    assert len(new) != len(own) or not np.allclose(new["x"], own["x"])


def test_no_zone_border_runs_down_a_walkway() -> None:
    """Carts drive along the cross aisle and the front walkway: each lies inside one zone per
    aisle column, so the ground-truth zone cannot flip with a few centimetres of the path."""
    spec = build_demo_store()
    for col in range(7):
        x = np.full(20, aisle_centre_x(col))
        cross = geometry.zone_of(spec, x, np.linspace(12.5, 14.3, 20))
        assert set(cross.tolist()) == {zone_for_aisle(0, col)}
    front = geometry.zone_of(spec, np.full(20, 15.0), np.linspace(3.1, 4.9, 20))
    assert set(front.tolist()) == {0}


def test_a_store_made_without_test_splits_gets_the_same_ones_added_later(
    tiny_store: Path, tmp_path: Path
) -> None:
    """`make demo` skips the test splits (only the localization bench reads them); adding them
    later with --if-stale writes the frames a full run writes and leaves the rest untouched."""
    from click.testing import CliRunner

    from worker.sim.cli import generate_cmd

    out = tmp_path / "store"
    args = ["--out", str(out), "--preset", "tiny", "--seed", "7"]
    first = CliRunner().invoke(generate_cmd, [*args, "--no-test-splits"])
    assert first.exit_code == 0, first.output
    assert not (out / "test_set").exists() and not (out / "test_conditions").exists()
    assert json.loads((out / "manifest.json").read_text())["test_splits"] is False
    kept = {k: v for k, v in _digest(out).items() if k != "manifest.json"}
    mtimes = {p: p.stat().st_mtime_ns for p in (out / "train_set").rglob("*") if p.is_file()}

    # a store without its test splits still serves a request that does not need them
    again = CliRunner().invoke(generate_cmd, [*args, "--no-test-splits", "--if-stale"])
    assert "up to date" in again.output

    added = CliRunner().invoke(generate_cmd, [*args, "--if-stale"])
    assert added.exit_code == 0 and "adding the test splits" in added.output, added.output
    assert _digest(out) == _digest(tiny_store), "the same bytes as a full run, manifest included"
    assert all(p.stat().st_mtime_ns == m for p, m in mtimes.items()), "training frames untouched"
    assert {k: v for k, v in _digest(out).items() if k in kept} == kept
