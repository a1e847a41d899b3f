"""Other store layouts, pose-free mapping videos and held-out test runs that do not retrace training."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from backend.domain.spec import StoreSpec
from worker.sim import geometry, layouts
from worker.sim.cli import demo_store
from worker.sim.generate import TOUR_CLEARANCE_M, _tour_track, generate, tour_plan
from worker.sim.paths import Planner
from worker.sim.render import Renderer
from worker.sim.routes import tours_for
from worker.sim.sessions import SHORT, ShopperSim
from worker.sim.splits import aisle_pass_mask, min_retrace_distance
from worker.sim.store import FAMILY, build_store, write_store_files
from worker.sim.textures import rng_for


@pytest.fixture(scope="module")
def lshape_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("lshape") / "store"
    generate(out, seed=7, preset="tiny", layout="lshape")
    return out


def _frames(path: Path) -> dict[str, np.ndarray]:
    return {k: np.asarray(v) for k, v in pq.read_table(path).to_pydict().items()}


def _longest_border_run(spec: StoreSpec, cell: float = 0.1, margin: float = 0.3) -> float:
    """Longest stretch of a zone border with free floor (carts) on both sides, in metres: a border
    across a walkway is as long as the walkway is wide; one down a walkway runs its whole length."""
    zid = geometry.zone_grid(spec, cell)
    free = ~geometry.occupancy_grid(spec, cell, margin_m=margin)
    best = 0
    for z, f in ((zid, free), (zid.T, free.T)):
        edge = (z[:, 1:] != z[:, :-1]) & f[:, 1:] & f[:, :-1]  # border between columns, per row
        for col in edge.T:  # runs along the border line
            run = 0
            for e in col:
                run = run + 1 if e else 0
                best = max(best, run)
    return best * cell


LAYOUT_CASES = [("crosswise", 0), ("lshape", 0), *[("random", s) for s in (*range(6), 26)]]


@pytest.mark.parametrize(("name", "seed"), LAYOUT_CASES)
def test_layout_has_12_to_20_zones_with_borders_on_shelf_lines(name: str, seed: int) -> None:
    spec, desc = build_store(name, seed)
    assert 12 <= len(spec.zones) <= 20
    assert desc["zones"] == len(spec.zones)
    aisles = [z for z in spec.zones if z.name.startswith("Aisle")]
    assert len(aisles) == len(spec.zones) - 2
    # every aisle has its own department and sign; look-alike aisles share product families
    assert len({z.department for z in aisles}) == len(aisles)
    families = [FAMILY[z.department] for z in aisles]
    assert max(families.count(f) for f in set(families)) >= 3
    # each zone has floor a cart can stand on
    grid = geometry.Grid.for_spec(spec, 0.2)
    gx, gy = grid.centres()
    zid = geometry.zone_of(spec, gx, gy)
    free = ~geometry.blocked(spec, gx, gy, 0.45)
    for z in spec.zones:
        assert ((zid == z.id) & free).sum() >= 10, z.name
    # free floor is covered by zones, and no border runs down a walkway
    assert (zid[free] >= 0).all()
    assert _longest_border_run(spec) <= 2.6


def test_the_egocart_layout_is_unchanged_by_the_family() -> None:
    spec, desc = build_store("egocart")
    assert spec.slug == "demo" and desc["name"] == "egocart"
    assert spec.width_m * spec.height_m == pytest.approx(782.0)


def test_lshape_is_not_a_rectangle() -> None:
    spec, desc = build_store("lshape")
    assert desc["params"]["notch"] is True  # type: ignore[index]
    # the back corner over the produce area (right side here) is a wall block, no zone there
    x, y = np.array([spec.width_m - 1.5]), np.array([spec.height_m - 1.5])
    assert geometry.blocked(spec, x, y)[0] and geometry.zone_of(spec, x, y)[0] == -1
    occ = geometry.occupancy_grid(spec, 0.2)
    assert occ[-8:, -8:].all() and not occ[-8:, : occ.shape[1] // 2].all()


def test_random_layouts_differ_by_seed_and_repeat_by_seed(tmp_path: Path) -> None:
    a, b = layouts.params_for("random", 11), layouts.params_for("random", 12)
    assert a != b
    assert build_store("random", 11)[0] != build_store("random", 12)[0]
    for i in (1, 2):
        spec, desc = build_store("random", 11)
        write_store_files(spec, tmp_path / f"r{i}", layout=desc)
    assert (tmp_path / "r1" / "store.json").read_bytes() == (
        tmp_path / "r2" / "store.json"
    ).read_bytes()
    doc = json.loads((tmp_path / "r1" / "store.json").read_text())
    assert doc["layout"]["name"] == "random" and doc["layout"]["params"]["department_seed"] >= 0
    assert StoreSpec.load(tmp_path / "r1" / "store.json").slug == "demo-random-11"


@pytest.mark.parametrize("seed", [3, 4])
def test_random_layout_tours_and_shoppers_cover_the_store(seed: int) -> None:
    """Tours made from the layout description drive every aisle without touching a shelf, and
    shoppers get from the entrance through a checkout to the exit."""
    spec, _desc = build_store("random", seed)
    planner = Planner(spec, clearance_m=TOUR_CLEARANCE_M, smooth_margin_m=0.3)
    tour = tours_for("random", seed)
    parity, offset, held_out = tour_plan("test", 0)
    track = _tour_track(planner, spec, tour(parity, offset, "full", held_out), 0.9)
    smp = track.sample(np.arange(0.0, track.duration, 0.5))
    assert not geometry.blocked(spec, smp["x"], smp["y"], 0.2).any()
    visited = set(geometry.zone_of(spec, smp["x"], smp["y"]).tolist())
    assert visited >= {z.id for z in spec.zones}
    sim = ShopperSim(spec, seed)
    trip = sim.plan(rng_for("t", seed), SHORT)
    s = trip.sample(np.arange(0.0, trip.duration, 1.0))
    assert not geometry.blocked(spec, s["x"], s["y"], 0.2).any()
    assert np.hypot(s["x"][-1] - spec.exit[0], s["y"][-1] - spec.exit[1]) < 0.6  # type: ignore[index]


def test_lshape_store_files(lshape_store: Path) -> None:
    spec = StoreSpec.load(lshape_store / "store.json")
    man = json.loads((lshape_store / "manifest.json").read_text())
    assert man["layout"]["name"] == "lshape" and spec.slug == "demo-lshape"
    assert json.loads((lshape_store / "store.json").read_text())["layout"] == man["layout"]
    lines = (lshape_store / "train_set" / "train_set.txt").read_text().splitlines()
    assert len(lines) == 240
    for line in lines:
        x, y = map(float, line.split()[2:4])
        assert int(line.split()[6]) == int(geometry.zone_of(spec, np.array([x]), np.array([y]))[0])
        assert not geometry.blocked(spec, np.array([x]), np.array([y]), 0.2)[0]


def test_mapping_videos_have_depth_and_no_poses(lshape_store: Path) -> None:
    """A store owner's mapping drive: a plain video per training run at 10 fps and its depth
    stream, nothing that says where the cart was."""
    mapping = lshape_store / "mapping"
    man = json.loads((lshape_store / "manifest.json").read_text())
    train_runs = [r for r in man["runs"] if r["split"] == "train"]
    names = sorted(p.name for p in mapping.iterdir())
    assert names == sorted(
        n for r in train_runs for n in (f"{r['run_id']}.mp4", f"{r['run_id']}_depth")
    )
    files = [p for p in mapping.rglob("*") if p.is_file()]
    assert {p.suffix for p in files} == {".mp4", ".png"}  # no txt / parquet / csv / json poses
    spec = StoreSpec.load(lshape_store / "store.json")
    for r in train_runs:
        cap = cv2.VideoCapture(str(mapping / f"{r['run_id']}.mp4"))
        assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(10.0)
        frames = []
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            frames.append(frame)
        depth = sorted((mapping / f"{r['run_id']}_depth").iterdir())
        assert [p.name for p in depth] == [f"{k:06d}.png" for k in range(len(frames))]
        # the whole run at 10 fps, not the sparse training frames strung together
        assert len(frames) == int(np.ceil(r["duration_s"] * 10 - 1e-9))
        assert len(frames) > 5 * r["frames"]
        assert frames[0].shape == (120, 160, 3)
        d0 = cv2.imread(str(depth[0]), cv2.IMREAD_UNCHANGED)
        assert d0.dtype == np.uint16 and d0.shape == (120, 160)
        # frame 0 is the cart at the entrance facing into the store: its depth is that view's
        ex, ey = spec.entrance  # type: ignore[misc]
        _rgb, want = Renderer(spec, 160, 120, seed=7).render(ex, ey, 0.0, 1.0)
        assert np.median(np.abs(d0.astype(float) - want * 1000)) < 5
        # consecutive video frames are 0.1 s apart: mostly small changes, not jumps between views
        diffs = [np.mean(np.abs(a.astype(float) - b)) for a, b in itertools.pairwise(frames)]
        assert np.median(diffs) < 20


def test_the_hidden_truth_of_mapping_frames_is_the_generators_own(lshape_store: Path) -> None:
    """The onboarding bench scores labels against poses planned again from the manifest: they must
    be where the generator drove, at every mapping video frame (checked at the training frames,
    which the generator sampled from the same tracks)."""
    from worker.sim.truth import mapping_truth

    truth = mapping_truth(lshape_store)
    man = json.loads((lshape_store / "manifest.json").read_text())
    train = _frames(lshape_store / "train_set" / "frames.parquet")
    assert set(truth) == {m["run_id"] for m in man["mapping"]}
    for m in man["mapping"]:
        g = truth[m["run_id"]]
        assert len(g["x"]) == m["frames"]
        assert np.allclose(g["t"][:3], [0.0, 0.1, 0.2])
        sel = train["run_id"] == m["run_id"]
        t = train["t"][sel]
        # the mapping frames lie 0.1 s apart on the same track: interpolate to the training times
        x = np.interp(t, g["t"], g["x"])
        y = np.interp(t, g["t"], g["y"])
        assert np.max(np.hypot(x - train["x"][sel], y - train["y"][sel])) < 0.1


@pytest.mark.parametrize("which", ["egocart", "lshape"])
def test_test_runs_do_not_retrace_training_passes(
    which: str, tiny_store: Path, lshape_store: Path
) -> None:
    root = tiny_store if which == "egocart" else lshape_store
    spec = StoreSpec.load(root / "store.json")
    train = _frames(root / "train_set" / "frames.parquet")
    test = _frames(root / "test_set" / "frames.parquet")
    mask = aisle_pass_mask(spec, test)
    assert mask.sum() >= 10  # the tiny test run drives aisles
    assert min_retrace_distance(train, test, mask) >= 0.3
    # the checker itself: a training frame re-used as a test frame is at distance 0
    assert min_retrace_distance(train, {k: v[:5] for k, v in train.items()}) == pytest.approx(0.0)


def test_cli_if_stale_knows_the_layout(lshape_store: Path) -> None:
    res = CliRunner().invoke(
        demo_store,
        [
            "generate",
            "--out",
            str(lshape_store),
            "--preset",
            "tiny",
            "--seed",
            "7",
            "--layout",
            "lshape",
            "--if-stale",
        ],
    )
    assert res.exit_code == 0 and "up to date" in res.output
    res = CliRunner().invoke(demo_store, ["generate", "--out", "x", "--layout", "nope"])
    assert res.exit_code != 0 and "nope" in res.output


def test_the_onboarding_bench_scores_labels_against_that_truth(
    lshape_store: Path, tmp_path: Path
) -> None:
    """The bench's scoring on a placement whose first piece is the true path (seen in a turned
    frame and turned back) and whose second is 3 m off: the first scores zero error and trains the
    same labels as the exact poses, the second is listed as misplaced."""
    from worker.mapping.bench import exact_labels, piece_true_error, score_labels
    from worker.mapping.labels import write_labels
    from worker.sim.truth import mapping_truth

    spec = StoreSpec.load(lshape_store / "store.json")
    truth = mapping_truth(lshape_store)
    rid = sorted(truth)[0]
    g = truth[rid]
    n = len(g["x"])
    th = np.pi / 2
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    pieces = []
    for i, (a, b, shift) in enumerate(((0, n // 2, 0.0), (n // 2 + 5, n, 3.0))):
        f = np.arange(a, b, 3)
        xy = np.c_[g["x"][f], g["y"][f]] @ R  # the path in a frame turned by -90 deg
        uv = np.c_[g["u"][f], g["v"][f]] @ R
        pl = {"R": R.tolist(), "t": [shift, 0.0], "method": "search", "cost": 0.05,
              "blocked_frac": 0.0, "scan_m": 0.05, "margin": 0.2, "residual_m": None}  # fmt: skip
        pieces.append(
            {"id": f"{rid}.{i}", "run_id": rid, "frames": f.tolist(),
             "span_s": [a / 10, b / 10], "xy": xy.tolist(), "uv": uv.tolist(), "scale": 1.0,
             "checks": {}, "candidate": pl, "placement": pl, "status": "placed"}
        )  # fmt: skip
    video = lshape_store / "mapping" / f"{rid}.mp4"
    run = {"run_id": rid, "video": str(video), "fps": 10.0, "n_frames": n, "width": 160,
           "height": 120, "keyframes": 0, "depth": True}  # fmt: skip
    doc = {"version": 1, "store_id": spec.slug, "runs": [run], "pieces": pieces,
           "unplaced_spans": []}  # fmt: skip

    # the sweeps' per-piece error: the turned-back true path is exact, the shifted one 3 m off
    assert piece_true_error(pieces[0], truth) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert piece_true_error(pieces[1], truth) == pytest.approx((3.0, 0.0), abs=1e-6)
    sc = score_labels(doc, truth)
    assert [m["piece"] for m in sc["misplaced_pieces"]] == [f"{rid}.1"]
    assert sc["misplaced_pieces"][0]["median_err_m"] == pytest.approx(3.0, abs=0.01)
    assert sc["labelled_frac"] > 0.9  # the 0.5 s between the pieces is bridged
    doc["pieces"] = pieces[:1]
    sc = score_labels(doc, truth)
    # frames between keyframes are interpolated: exact on straight stretches, a little off in turns
    assert sc["pos_err_m"]["max"] < 0.05 and sc["heading_err_deg"]["mean"] < 0.5

    res = write_labels(doc, spec, tmp_path / "labels", 3.0)
    assert exact_labels(tmp_path / "labels", truth, spec, tmp_path / "exact") == res["frames"]
    ours = (tmp_path / "labels" / "train_set" / "train_set.txt").read_text().splitlines()
    exact = (tmp_path / "exact" / "train_set" / "train_set.txt").read_text().splitlines()
    for a, b in zip(ours, exact, strict=True):
        pa_, pb = a.split(), b.split()
        assert pa_[:2] == pb[:2]  # the same image, only the label may differ
        assert np.allclose([float(v) for v in pa_[2:6]], [float(v) for v in pb[2:6]], atol=0.05)
        assert pa_[6] == pb[6] or abs(float(pa_[2]) - float(pb[2])) < 0.05
