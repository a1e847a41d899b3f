"""`egocart bench onboarding`: map rendered trips of the demo store from video + depth alone,
then score the labels against the hidden ground truth.

The stand-in for the admin: a piece the search does not place gets, for at most 3 of its
keyframes (far apart), the ground-truth position plus 0.2 m of random error, as clicks.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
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


def _stats(e: np.ndarray) -> dict[str, float]:
    if len(e) == 0:
        return {}
    return {
        "mean": round(float(e.mean()), 3),
        "median": round(float(np.median(e)), 3),
        "p90": round(float(np.percentile(e, 90)), 3),
        "max": round(float(e.max()), 3),
    }


@click.command("onboarding")
@click.option(
    "--trip", "trips", multiple=True, type=click.Choice(sorted(TRIPS)), default=("produce",)
)
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
@click.option("--seed", default=0, show_default=True)
@click.option("--keep", type=click.Path(path_type=Path, file_okay=False), help="Keep files here.")
def bench_onboarding(
    trips: tuple[str, ...], json_out: Path | None, seed: int, keep: Path | None
) -> None:
    """Label error of `egocart map` against hidden ground truth; frames placed; clicks used."""
    from worker.mapping.doc import set_points
    from worker.mapping.labels import frame_poses
    from worker.mapping.pipeline import map_runs
    from worker.mapping.synth import render_mapping_run
    from worker.sim.paths import Planner
    from worker.sim.store import build_demo_store

    spec = build_demo_store()
    planner = Planner(spec)
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory(prefix="egocart-bench-onb-") as tmp:
        root = keep or Path(tmp)
        vids = []
        t0 = time.perf_counter()
        for name in trips:
            vids.append(
                render_mapping_run(
                    spec, root / "mapping", root / "hidden", name, TRIPS[name], planner=planner
                )
            )
        t_render = time.perf_counter() - t0
        t0 = time.perf_counter()
        doc = map_runs(spec, vids, root / "work", threads=1)
        t_map = time.perf_counter() - t0
        auto = sum(p["status"] == "placed" for p in doc["pieces"])
        clicks = 0
        for p in doc["pieces"]:
            if p["status"] == "placed":
                continue
            g = np.load(root / "hidden" / f"{p['run_id']}.npz")
            fr = np.asarray(p["frames"])
            pick = fr[np.linspace(0, len(fr) - 1, min(3, len(fr))).astype(int)]
            pairs = [
                (
                    int(f),
                    float(g["x"][f] + rng.normal(0, 0.2)),
                    float(g["y"][f] + rng.normal(0, 0.2)),
                )
                for f in pick
            ]
            set_points(doc, p["id"], pairs, spec)
            clicks += len(pairs)
        out: dict[str, Any] = {"trips": {}, "machine_load": os.getloadavg()[0]}
        all_e, all_h, n_lab, n_all = [], [], 0, 0
        for r in doc["runs"]:
            g = np.load(root / "hidden" / f"{r['run_id']}.npz")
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
                "labelled_frac": round(float(ok.mean()), 3),
                "pos_err_m": _stats(e),
                "heading_err_deg": _stats(h),
            }
        e, h = np.concatenate(all_e), np.concatenate(all_h)
        out.update(
            {
                "pieces": len(doc["pieces"]),
                "placed_by_search": auto,
                "placed_with_clicks": len(doc["pieces"]) - auto,
                "clicks": clicks,
                "share_placed_without_clicks": round(auto / max(1, len(doc["pieces"])), 3),
                "labelled_frac": round(n_lab / max(1, n_all), 3),
                "pos_err_m": _stats(e),
                "heading_err_deg": _stats(h),
                "render_s": round(t_render, 1),
                "map_s": round(t_map, 1),
                "map_s_per_100_frames": round(100 * t_map / max(1, n_all), 1),
            }
        )
        if keep:
            (root / "placement.json").write_text(json.dumps(doc))
    text = json.dumps(out, indent=1)
    click.echo(text)
    if json_out:
        json_out.write_text(text + "\n")
