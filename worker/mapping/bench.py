"""`egocart bench onboarding`: map mapping videos from video + depth alone, then score the labels
against the hidden ground truth; with ``--data STORE --train``, also train a model on those labels
and compare it with the exact-pose model on the store's held-out shopper sessions.

Two sources of mapping videos:

* ``--trip NAME``: short trips of the demo store rendered by the bench itself (the original probe);
* ``--data STORE``: a store made by `egocart demo-store generate` (any layout): every
  ``mapping/<run>.mp4`` with its depth, the whole store. The ground truth of those frames is planned
  again from the store's manifest (`worker.sim.truth`), never read by the mapping itself.

The stand-in for the admin: a piece the search does not place gets, for at most 3 of its
keyframes (far apart), the ground-truth position plus 0.2 m of random error, as clicks; after each,
the other pieces of its run are searched again chained from it (as the store page does), and the
same clicks without that search are scored beside it (``without_rechain``). The clicks go in time
order; ``longest_first`` scores an admin who always clicks the longest waiting piece next, so the
pieces before it can be placed by the backward walk (``chain-back``).
"""

from __future__ import annotations

import copy
import json
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import click
import numpy as np

TRIPS: dict[str, list[list[tuple[float, float]]]] = {
    # entrance -> produce lane -> across -> back down (the test's trip)
    "produce": [[(1.45, 10.0)], [(4.05, 10.0), (4.05, 5.0)]],
    # entrance -> front walkway -> up aisle 1 -> cross aisle -> down aisle 2 (look-alike aisles)
    "aisles": [[(1.45, 4.5), (11.2, 4.5)], [(11.2, 12.9)], [(13.9, 12.9)], [(13.9, 5.0)]],
}
WRONG_PLACE_M = 1.0  # a placed piece whose median error exceeds this is in the wrong place


def _stats(e: np.ndarray) -> dict[str, float]:
    if len(e) == 0:
        return {}
    return {
        "mean": round(float(e.mean()), 3),
        "median": round(float(np.median(e)), 3),
        "p90": round(float(np.percentile(e, 90)), 3),
        "max": round(float(e.max()), 3),
    }


def _map_one(args: tuple[Any, Path, Path, int, Any]) -> dict[str, Any]:
    """One run as one worker slot's `map` job does it: on ``threads`` cores; ``setting``: a
    sweep's (SfM settings, keyframe rule), None for the product's."""
    from worker.mapping.pipeline import map_runs

    spec, video, work, threads, setting = args
    kw = {} if setting is None else {"sfm": setting[0], "keyframes": setting[1]}
    return map_runs(spec, [video], work / video.stem, threads=threads, **kw)


def store_videos(data: Path, runs: str = "") -> list[Path]:
    """A generated store's ``mapping/<run>.mp4`` videos, only ``runs`` (comma-separated) when
    given; refused in words when there are none."""
    vids = sorted((data / "mapping").glob("*.mp4"))
    if runs:
        want = {r.strip() for r in runs.split(",") if r.strip()}
        vids = [v for v in vids if v.stem in want]
    if not vids:
        raise click.ClickException(f"no mapping videos in {data / 'mapping'}")
    return vids


def map_parallel(
    spec: Any,
    videos: list[Path],
    work: Path,
    workers: int,
    threads: int = 1,
    setting: Any = None,
) -> dict[str, Any]:
    """Map each video as its own job, ``workers`` at a time (longest first) on ``threads`` cores
    each, merged in order."""
    order = sorted(videos, key=lambda v: -v.stat().st_size)
    args = [(spec, v, work, threads, setting) for v in order]
    if workers <= 1:
        docs = {v: _map_one(a) for v, a in zip(order, args, strict=True)}
    else:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            docs = dict(zip(order, ex.map(_map_one, args), strict=True))
    merged: dict[str, Any] = {"version": 1, "store_id": spec.slug, "runs": [], "pieces": []}
    merged["unplaced_spans"] = []
    for v in videos:
        d = docs[v]
        merged.setdefault("camera", d.get("camera"))
        for k in ("runs", "pieces", "unplaced_spans"):
            merged[k] += d[k]
    return merged


def stand_in_points(
    d: dict[str, Any], truth: dict[str, dict[str, np.ndarray]], rng: np.random.Generator
) -> list[tuple[int, float, float]]:
    """The admin stand-in's clicks on a piece: (frame, x, y) at up to 3 of its keyframes, far
    apart, the true position plus 0.2 m of noise."""
    tr = truth[d["run_id"]]
    fr = np.asarray(d["frames"])
    pick = fr[np.linspace(0, len(fr) - 1, min(3, len(fr))).astype(int)]
    return [
        (int(f), float(tr["x"][f] + rng.normal(0, 0.2)), float(tr["y"][f] + rng.normal(0, 0.2)))
        for f in pick
    ]


def click_stand_in(
    doc: dict[str, Any],
    truth: dict[str, dict[str, np.ndarray]],
    spec: Any,
    seed: int,
    rechain: bool = True,
    rules: Any = None,
    order: str = "time",
) -> tuple[int, list[str]]:
    """Give every piece the search left unplaced <= 3 noisy ground-truth clicks; returns (clicks,
    ids of the pieces placed anew by the chained search after a click). With ``rechain`` the other
    pieces of the run are searched again chained from each clicked piece (later ones forward,
    earlier ones backward), as the store page and `egocart map points --store-json` do, so they
    may need no clicks. ``order``: "time" clicks the waiting pieces in time order (so only the
    forward walk can place any), "longest" always the waiting piece with the most keyframes next
    (what an admin who starts with the clearest piece does: the backward walk then places the
    short pieces before it too). ``rules``: a sweep's ``PlacementRules`` for that search (None:
    the product's)."""
    from backend.domain.planfit import RULES, PlanGrids, rechain_after, settle_points
    from worker.mapping.doc import set_points

    if order not in ("time", "longest"):
        raise ValueError(f"unknown click order {order!r}")
    rng = np.random.default_rng(seed)
    g = PlanGrids.for_spec(spec)
    clicks, again = 0, []
    pieces = sorted(doc["pieces"], key=lambda d: (d["run_id"], int(d["frames"][0])))
    clicked: set[str] = set()
    while True:
        waiting = [p for p in pieces if p["status"] != "placed" and p["id"] not in clicked]
        if not waiting:
            break
        p = waiting[0] if order == "time" else max(waiting, key=lambda d: len(d["frames"]))
        clicked.add(p["id"])
        pairs = stand_in_points(p, truth, rng)
        set_points(doc, p["id"], pairs, spec, (rules or RULES).points_max_residual_m)
        clicks += len(pairs)
        if p["status"] != "placed":
            continue  # the points do not fit the piece's path: it stays out of the labels
        settle_points(p, g, rules or RULES, spec=spec)
        if rechain:
            again += rechain_after(doc, p["id"], g, rules or RULES)
    return clicks, again


def add_scans(doc: dict[str, Any], spec: Any) -> int:
    """Give the pieces of a placement file written before scans were kept their depth scans,
    from the runs' depth frames (as `egocart map` computes them); returns how many were added."""
    from backend.domain.planfit import scan_json
    from worker.mapping.camera import Intrinsics
    from worker.mapping.doc import piece_from_doc
    from worker.mapping.pipeline import depth_dir_for, piece_scan, run_depth

    cam = Intrinsics(height_m=spec.camera_height_m)
    runs = {r["run_id"]: r for r in doc["runs"]}
    n = 0
    for d in doc["pieces"]:
        run = runs[d["run_id"]]
        if d.get("scan") or d.get("scale") is None or depth_dir_for(Path(run["video"])) is None:
            continue
        c, depth_of = run_depth(run, cam)
        d["scan"] = scan_json(piece_scan(piece_from_doc(d), depth_of, c))
        n += 1
    return n


def piece_true_error(
    d: dict[str, Any], truth: dict[str, dict[str, np.ndarray]]
) -> tuple[float, float]:
    """A placed piece's true error as placed: the median over its keyframes of the position
    error (m) and of the heading error (deg) against the hidden ground truth of its run."""
    from worker.mapping.doc import piece_from_doc

    p = piece_from_doc(d)
    R, t = np.asarray(d["placement"]["R"]), np.asarray(d["placement"]["t"])
    W, U = p.xy @ R.T + t, p.uv @ R.T
    g = truth[d["run_id"]]
    f = np.minimum(p.frames, len(g["x"]) - 1)
    a = (U[:, 0] + 1j * U[:, 1]) / (g["u"][f] + 1j * g["v"][f])
    pos = float(np.median(np.hypot(W[:, 0] - g["x"][f], W[:, 1] - g["y"][f])))
    return pos, float(np.median(np.degrees(np.abs(np.angle(a)))))


def score_labels(doc: dict[str, Any], truth: dict[str, dict[str, np.ndarray]]) -> dict[str, Any]:
    """Label error of every labelled video frame against the ground truth, per run and overall;
    pieces placed more than ``WRONG_PLACE_M`` off (median) are listed as misplaced."""
    from worker.mapping.labels import frame_poses

    out: dict[str, Any] = {"trips": {}}
    all_e, all_h, n_lab, n_all = [], [], 0, 0
    for r in doc["runs"]:
        g = truth[r["run_id"]]
        fp = frame_poses(doc, r["run_id"])
        n = min(len(fp["valid"]), len(g["x"]))
        ok = fp["valid"][:n]
        e = np.hypot(fp["x"][:n][ok] - g["x"][:n][ok], fp["y"][:n][ok] - g["y"][:n][ok])
        a = (fp["u"][:n][ok] + 1j * fp["v"][:n][ok]) / (g["u"][:n][ok] + 1j * g["v"][:n][ok])
        h = np.degrees(np.abs(np.angle(a)))
        all_e.append(e)
        all_h.append(h)
        n_lab += int(ok.sum())
        n_all += n
        out["trips"][r["run_id"]] = {
            "frames": n,
            "keyframes": r["keyframes"],
            "labelled_frac": round(float(ok.mean()), 3) if n else 0.0,
            "pos_err_m": _stats(e),
            "heading_err_deg": _stats(h),
        }
    misplaced = []
    for d in doc["pieces"]:
        if d.get("placement") is None:
            continue
        med = piece_true_error(d, truth)[0]
        if med > WRONG_PLACE_M:
            misplaced.append(
                {"piece": d["id"], "span_s": d["span_s"], "median_err_m": round(med, 2),
                 "method": d["placement"].get("method")}
            )  # fmt: skip
    e = np.concatenate(all_e) if all_e else np.zeros(0)
    h = np.concatenate(all_h) if all_h else np.zeros(0)
    out.update(
        {
            "labelled_frac": round(n_lab / max(1, n_all), 3),
            "frames": n_all,
            "pos_err_m": _stats(e),
            "heading_err_deg": _stats(h),
            # labelled frames more than 30 deg off in heading: a wrong piece, not noise
            "heading_off_30_pct": round(100 * float(np.mean(h > 30)), 2) if len(h) else None,
            "misplaced_pieces": misplaced,
        }
    )
    return out


def labels_png(
    store_dir: Path,
    doc: dict[str, Any],
    truth: dict[str, dict[str, np.ndarray]],
    auto_ids: set[str],
    misplaced_ids: set[str],
    out: Path,
    scale: float = 1.5,
) -> None:
    """The store's floor plan with the true paths (grey) and every placed piece's keyframes:
    green placed by the search, blue placed from clicks, red placed more than a metre off."""
    from PIL import Image, ImageDraw

    from backend.domain.spec import StoreSpec

    spec = StoreSpec.load(store_dir / "store.json")
    if spec.floorplan is None:
        raise click.ClickException(f"{store_dir / 'store.json'} has no floor plan to draw on")
    plan = Image.open(store_dir / spec.floorplan.file).convert("RGB")
    plan = plan.resize((round(plan.width * scale), round(plan.height * scale)))
    (a, b, c), (d, e, f) = spec.floorplan.pixel_to_metre
    inv = np.linalg.inv(np.array([[a, b, c], [d, e, f], [0.0, 0.0, 1.0]]))

    def px(x: np.ndarray, y: np.ndarray) -> list[tuple[float, float]]:
        q = inv @ np.vstack([x, y, np.ones_like(x)])
        return list(zip((q[0] + 0.5) * scale, (q[1] + 0.5) * scale, strict=True))

    img = Image.blend(plan, Image.new("RGB", plan.size, "white"), 0.35)
    dr = ImageDraw.Draw(img)
    for r in doc["runs"]:
        g = truth[r["run_id"]]
        dr.line(px(g["x"], g["y"]), fill=(150, 150, 150), width=1)
    for p in doc["pieces"]:
        if p.get("placement") is None:
            continue
        R, t = np.asarray(p["placement"]["R"]), np.asarray(p["placement"]["t"])
        W = np.asarray(p["xy"]) @ R.T + t
        col = (
            (220, 30, 30)
            if p["id"] in misplaced_ids
            else (20, 160, 60)
            if p["id"] in auto_ids
            else (40, 90, 220)
        )
        pts = px(W[:, 0], W[:, 1])
        dr.line(pts, fill=col, width=3)
    dr.rectangle((4, 4, 330, 50), fill="white")
    dr.text((10, 8), "grey: true path   green: placed by the search", fill=(0, 0, 0))
    dr.text((10, 22), "blue: placed from the admin's clicks", fill=(40, 90, 220))
    dr.text((10, 36), "red: placed more than 1 m off", fill=(220, 30, 30))
    out.parent.mkdir(parents=True, exist_ok=True)
    img.save(out)


def exact_labels(
    labels: Path, truth: dict[str, dict[str, np.ndarray]], spec: Any, out: Path
) -> int:
    """The same labelled frames (images shared) with their true poses and zones: a model trained
    on them differs from the onboarded one only by the labels."""
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    from worker.sim import geometry

    src, dst = labels / "train_set", out / "train_set"
    shutil.rmtree(dst, ignore_errors=True)
    dst.mkdir(parents=True)
    for sub in ("rgb", "depth"):
        os.symlink((src / sub).resolve(), dst / sub)
    tab = pq.read_table(src / "frames.parquet").to_pandas().sort_values("line")
    rows: list[dict[str, Any]] = []
    lines: list[str] = []
    for r in tab.to_dict("records"):
        g, i = truth[str(r["run_id"])], int(r["frame_in_run"])
        x, y, u, v = (float(g[c][i]) for c in ("x", "y", "u", "v"))
        z = int(geometry.zone_of(spec, np.array([x]), np.array([y]))[0])
        if z < 0:
            continue
        lines.append(f"{r['rgb']} {r['depth']} {x:.6f} {y:.6f} {u:.9f} {v:.9f} {z}")
        rows.append({**r, "line": len(rows), "x": x, "y": y, "u": u, "v": v, "zone_id": z,
                     "source": "exact"})  # fmt: skip
    (dst / "train_set.txt").write_text("\n".join(lines) + "\n")
    pq.write_table(pa.Table.from_pylist(rows), dst / "frames.parquet", compression="zstd")
    return len(lines)


def _train(spec: Any, split_root: Path, out: Path, epochs: int, cache: Path) -> dict[str, Any]:
    from worker.localize.dataset import find_split, load_egocart_split
    from worker.train.trainer import TrainConfig, train_store_model

    frames = load_egocart_split(find_split(split_root, "train_set"), len(spec.zones))
    cfg = TrainConfig(epochs=epochs, cache_dir=cache)
    t0 = time.perf_counter()
    metrics = train_store_model(spec, frames, out, cfg)
    return {
        "frames": len(frames),
        "train_s": round(time.perf_counter() - t0, 1),
        "val": metrics.get("val"),
    }


def _sessions_summary(res: dict[str, Any]) -> dict[str, Any]:
    rows = res.get("sessions", [])
    d = [s["dwell_error_pct"] for s in rows]
    return {
        "dwell_error_pct": [round(x, 2) for x in d],
        "dwell_error_pct_mean": round(float(np.mean(d)), 2) if d else None,
        "dwell_error_pct_worst": round(float(np.max(d)), 2) if d else None,
        "zone_acc_pct": [round(s["zone_acc_pct"], 1) for s in rows],
        "pos_mean_m": [round(s["pos_mean_m"], 2) for s in rows],
        "verdicts": [s["verdict"] for s in rows],
    }


@click.command("onboarding")
@click.option(
    "--trip", "trips", multiple=True, type=click.Choice(sorted(TRIPS)),
    help="Render this short demo-store trip and map it (default: produce, when no --data).",
)  # fmt: skip
@click.option(
    "--data", type=click.Path(path_type=Path, file_okay=False, exists=True),
    help="A generated store: map all of its mapping/<run>.mp4 videos (the whole store).",
)  # fmt: skip
@click.option("--runs", default="", help="With --data: only these run ids (comma-separated).")
@click.option(
    "--placement", "placement_in", type=click.Path(path_type=Path, dir_okay=False, exists=True),
    help="With --data: skip mapping and use this placement file (one kept by --keep: "
    "placement-mapped.json as the map jobs left it, placement.json after the clicks).",
)  # fmt: skip
@click.option(
    "--replace/--no-replace", default=False, show_default=True,
    help="With --placement: place its pieces again from scratch with today's placement rules "
    "(the pieces from Structure from Motion stay; the clicks start again).",
)  # fmt: skip
@click.option(
    "--workers", default=2, show_default=True,
    help="With --data: runs mapped at once (as that many worker slots would).",
)  # fmt: skip
@click.option(
    "--threads", type=int, default=None,
    help="Cores per mapping job (default: the usable cores / --workers, as a worker gives each "
    "slot): its segments are reconstructed that many at once.",
)  # fmt: skip
@click.option(
    "--sfm", "sfm_try", default="",
    help="SfM settings or keyframe rule instead of the product's: key=value[,key=value], the "
    "keys of `bench sfm --try`.",
)  # fmt: skip
@click.option(
    "--train/--no-train", default=False, show_default=True,
    help="With --data: train a model on the labels and one on the exact poses (train_set/), and "
    "compare dwell error on the store's held-out shopper sessions.",
)  # fmt: skip
@click.option(
    "--baseline-model", type=click.Path(path_type=Path, file_okay=False, exists=True),
    help="With --train: the exact-pose model to compare with, instead of training one.",
)  # fmt: skip
@click.option("--sessions", "n_sessions", default=5, show_default=True)
@click.option("--epochs", default=30, show_default=True)
@click.option(
    "--label-fps", default=3.0, show_default=True,
    help="With --train: labelled frames per second of mapping video (the accept job's 3 fps).",
)  # fmt: skip
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
@click.option(
    "--png", type=click.Path(path_type=Path, dir_okay=False),
    help="With --data: draw the placed labels over the floor plan here.",
)  # fmt: skip
@click.option("--seed", default=0, show_default=True)
@click.option("--keep", type=click.Path(path_type=Path, file_okay=False), help="Keep files here.")
def bench_onboarding(
    trips: tuple[str, ...],
    data: Path | None,
    runs: str,
    placement_in: Path | None,
    replace: bool,
    workers: int,
    threads: int | None,
    sfm_try: str,
    train: bool,
    baseline_model: Path | None,
    n_sessions: int,
    epochs: int,
    label_fps: float,
    json_out: Path | None,
    png: Path | None,
    seed: int,
    keep: Path | None,
) -> None:
    """Label error of `egocart map` against hidden ground truth; frames placed; clicks used;
    with --data --train, dwell error of the onboarded model against the exact-pose one."""
    from backend.domain.spec import StoreSpec

    if data is None and train:
        raise click.UsageError("--train needs --data (a store with held-out sessions)")
    if data is not None and trips:
        raise click.UsageError("give --trip or --data, not both")
    if replace and placement_in is None:
        raise click.UsageError("--replace needs --placement")
    from worker.mapping.sfm_bench import parse_setting
    from worker.threads import slot_threads

    threads = threads or slot_threads(workers)
    setting = parse_setting(f"sfm:{sfm_try}")[1:] if sfm_try else None
    out: dict[str, Any] = {"machine_load_start": round(os.getloadavg()[0], 2)}
    if sfm_try:
        out["sfm"] = sfm_try
    with tempfile.TemporaryDirectory(prefix="egocart-bench-onb-") as tmp:
        root = keep or Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        if data is None:
            from worker.mapping.synth import render_mapping_run
            from worker.sim.paths import Planner
            from worker.sim.store import build_demo_store

            spec = build_demo_store()
            planner = Planner(spec)
            vids = [
                render_mapping_run(
                    spec, root / "mapping", root / "hidden", name, TRIPS[name], planner=planner
                )
                for name in trips or ("produce",)
            ]
            truth = {v.stem: dict(np.load(root / "hidden" / f"{v.stem}.npz")) for v in vids}
            out["render_s"] = round(time.perf_counter() - t0, 1)
            t0 = time.perf_counter()
            doc = map_parallel(spec, vids, root / "work", 1)
        else:
            from worker.sim.truth import mapping_truth

            spec = StoreSpec.load(data / "store.json")
            vids = store_videos(data, runs)
            out["store"] = {"data": str(data), "slug": spec.slug, "runs": [v.stem for v in vids]}
            if placement_in is not None:
                doc = json.loads(placement_in.read_text())
                out["placement_reused"] = str(placement_in)
                if replace:
                    from worker.sweeps.chain_placement import replace_doc

                    doc = replace_doc(spec, doc)
                    out["placement_replaced"] = True
            else:
                doc = map_parallel(spec, vids, root / "work", workers, threads, setting)
                if keep:  # the mapping's own result, before anything can fail after it
                    (root / "placement-mapped.json").write_text(json.dumps(doc))
            truth = mapping_truth(data)  # after mapping: the mapping never sees it
        t_map = time.perf_counter() - t0
        # placed by the search (a reused placement also holds the clicks it was given)
        auto_ids = {
            p["id"]
            for p in doc["pieces"]
            if p["status"] == "placed" and p["placement"]["method"] not in ("points", "moved")
        }
        auto = len(auto_ids)
        if placement_in is not None:
            out["scans_added"] = add_scans(doc, spec)
        # the same pieces and clicks without the chained search after each click, for comparison
        plain = copy.deepcopy(doc)
        clicks_plain, _ = click_stand_in(plain, truth, spec, seed, rechain=False)
        scored_plain = score_labels(plain, truth)
        # the admin starting with the longest waiting piece: the backward walk's share
        longest = copy.deepcopy(doc)
        clicks_longest, again_longest = click_stand_in(longest, truth, spec, seed, order="longest")
        scored_longest = score_labels(longest, truth)
        clicks, rechained = click_stand_in(doc, truth, spec, seed)
        out.update(score_labels(doc, truth))
        out["longest_first"] = {
            "clicks": clicks_longest,
            "placed_by_rechain": len(again_longest),
            "placed_by_chain_back": sum(
                (d.get("placement") or {}).get("method") == "chain-back" for d in longest["pieces"]
            ),
            "pos_err_m": scored_longest["pos_err_m"],
            "misplaced_pieces": scored_longest["misplaced_pieces"],
        }
        out["without_rechain"] = {
            "clicks": clicks_plain,
            "pos_err_m": scored_plain["pos_err_m"],
            "misplaced_pieces": scored_plain["misplaced_pieces"],
        }
        out.update(
            {
                "pieces": len(doc["pieces"]),
                "placed_by_search": auto,
                "placed_with_clicks": sum(
                    (d.get("placement") or {}).get("method") == "points" for d in doc["pieces"]
                ),
                "clicks": clicks,
                "placed_by_rechain": len(rechained),
                "rechained_pieces": rechained,
                "share_placed_without_clicks": round(auto / max(1, len(doc["pieces"])), 3),
                "map_s": round(t_map, 1),
                "map_workers": workers if data is not None else 1,
                "map_threads_per_job": threads if data is not None else 1,
                "map_s_per_100_frames": round(100 * t_map / max(1, out["frames"]), 1),
                "unplaced_spans": len(doc["unplaced_spans"]),
            }
        )
        if keep:
            (root / "placement.json").write_text(json.dumps(doc))
        if png and data is not None:
            bad = {m["piece"] for m in out["misplaced_pieces"]}
            labels_png(data, doc, truth, auto_ids, bad, png)
        if train and data is not None:
            out.update(
                _train_and_compare(
                    doc, spec, data, root, baseline_model, n_sessions, epochs, label_fps, truth
                )
            )
            # what the admin waits for: the map jobs, then the accept job (labels + training)
            onb = out["onboarded"]
            out["map_plus_train_s"] = round(t_map + onb["labels_s"] + onb["train_s"], 1)
        out["machine_load_end"] = round(os.getloadavg()[0], 2)
    text = json.dumps(out, indent=1)
    click.echo(text)
    if json_out:
        json_out.write_text(text + "\n")


def _train_and_compare(
    doc: dict[str, Any],
    spec: Any,
    data: Path,
    root: Path,
    baseline_model: Path | None,
    n_sessions: int,
    epochs: int,
    label_fps: float,
    truth: dict[str, dict[str, np.ndarray]],
) -> dict[str, Any]:
    """Labels -> model; exact poses -> model (or the given one); both on the held-out sessions."""
    from worker.localize.bench import evaluate_sessions
    from worker.mapping.labels import write_labels

    labels = root / "labels"
    labels.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = write_labels(doc, spec, labels, label_fps)
    labels_s = round(time.perf_counter() - t0, 1)
    cache = root / "cache"
    onb = _train(spec, labels, root / "model-onboarded", epochs, cache)
    onb["labels"] = {k: v for k, v in res.items() if k != "frames_per_zone"}
    onb["labels_s"] = labels_s  # the accept job writes the labels, then trains
    if baseline_model is None:
        # the same frames with their exact poses: what the labels would be if SfM and placement
        # were perfect (the frames SfM could not place are missing from both)
        exact_labels(labels, truth, spec, root / "labels-exact")
        base = _train(spec, root / "labels-exact", root / "model-exact", epochs, cache)
        baseline_model = root / "model-exact"
    else:
        base = {"model": str(baseline_model)}
    onb.update(
        _sessions_summary(evaluate_sessions(data, root / "model-onboarded", 3.0, n_sessions))
    )
    base.update(_sessions_summary(evaluate_sessions(data, baseline_model, 3.0, n_sessions)))
    ratio = None
    if onb.get("dwell_error_pct_mean") and base.get("dwell_error_pct_mean"):
        ratio = round(onb["dwell_error_pct_mean"] / base["dwell_error_pct_mean"], 2)
    return {"onboarded": onb, "exact_poses": base, "dwell_ratio_onboarded_vs_exact": ratio}
