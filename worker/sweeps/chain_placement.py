"""Sweep of the chained placement's second look, on pieces `egocart map` already reconstructed.

    python -m worker.sweeps.chain_placement --placement P.json --data STORE [--data ...]

P.json is a placement file kept by `egocart bench onboarding --data STORE --keep DIR`
(DIR/placement.json): its pieces hold each sub-model's path in its own frame, so placement can be
run again with other settings in seconds, without SfM. Every setting places every run from
scratch (`place_run`), then the bench's admin stand-in clicks the pieces left over, and the labels
are scored against the store's hidden ground truth (`worker.sim.truth`).

Use it on validation stores only: the onboarding figures reported in docs/onboarding.md for a
layout are measured on a layout this sweep never saw.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import click
import numpy as np

from backend.domain.planfit import (
    RULES,
    PlacementRules,
    judge_plan_fit,
    mark_chains,
    scan_json,
    scan_of,
)
from backend.domain.spec import StoreSpec
from worker.mapping.camera import Intrinsics
from worker.mapping.doc import piece_from_doc, placement_json
from worker.mapping.pipeline import place_run, run_depth
from worker.mapping.placement import PlanGrids

SETTINGS: list[tuple[float, float]] = [
    # (re-check when the chained pose costs more than this, widen the search by this many metres)
    (float("inf"), 0.0),  # no second look (the rule before this sweep)
    (0.12, 2.0),
    (0.10, 2.0),
    (0.09, 2.0),
    (0.10, 3.0),
    (0.08, 3.0),
]


def replace_doc(
    spec: StoreSpec, doc: dict[str, Any], rules: PlacementRules = RULES
) -> dict[str, Any]:
    """The document with every piece placed again from scratch with these rules (and its depth
    scan kept, computed from the run's depth frames unless the document has it already), each
    run judged by its plan fit as the map job judges it."""
    out = copy.deepcopy(doc)
    cam = Intrinsics(height_m=spec.camera_height_m)
    grids = PlanGrids.for_spec(spec, cam.height_m)
    for run in out["runs"]:
        ps = [d for d in out["pieces"] if d["run_id"] == run["run_id"]]
        ps.sort(key=lambda d: d["frames"][0])
        pieces = [piece_from_doc(d) for d in ps]
        c, depth_of = run_depth(run, cam)
        scans: list[np.ndarray | None] = []
        res = place_run(
            spec, grids, pieces, depth_of, float(run["fps"]), c, scans=scans,
            known_scans=[scan_of(d) for d in ps], rules=rules,
        )  # fmt: skip
        for d, (pl, ok), scan in zip(ps, res, scans, strict=True):
            d["candidate"] = placement_json(pl)
            d["placement"] = placement_json(pl) if ok else None
            d["status"] = "placed" if ok else "needs points"
            d["scan"] = None if scan is None else scan_json(scan)
        mark_chains(ps, rules)
        judge_plan_fit(run, ps)
    return out


def only_runs(doc: dict[str, Any], runs: str) -> dict[str, Any]:
    """The document cut to these run ids (comma-separated; empty: all), e.g. the validation run."""
    want = {r.strip() for r in runs.split(",") if r.strip()}
    if not want:
        return doc
    return {
        **doc,
        "runs": [r for r in doc["runs"] if r["run_id"] in want],
        "pieces": [d for d in doc["pieces"] if d["run_id"] in want],
        "unplaced_spans": [u for u in doc["unplaced_spans"] if u["run_id"] in want],
    }


def placement_and_store_options(f: Any) -> Any:
    """--placement P.json --data STORE, repeatable in pairs (a kept placement file and its store),
    and --runs (only these runs of each: the validation runs)."""
    f = click.option("--runs", default="", help="Only these run ids (comma-separated).")(f)
    f = click.option(
        "--data", "datas", multiple=True, required=True,
        type=click.Path(path_type=Path, file_okay=False, exists=True),
    )(f)  # fmt: skip
    return click.option(
        "--placement", "placements", multiple=True, required=True,
        type=click.Path(path_type=Path, dir_okay=False, exists=True),
    )(f)  # fmt: skip


@click.command()
@placement_and_store_options
def main(placements: tuple[Path, ...], datas: tuple[Path, ...], runs: str) -> None:
    from worker.mapping.bench import click_stand_in, score_labels
    from worker.sim.truth import mapping_truth

    stores = []
    for p, d in zip(placements, datas, strict=True):
        doc = only_runs(json.loads(p.read_text()), runs)
        stores.append((doc, StoreSpec.load(d / "store.json"), mapping_truth(d)))
    print("recheck  wide  | pieces  by search  misplaced  clicks | labelled  pos mean  p90  max")
    for recheck, wide in SETTINGS:
        tot = {"pieces": 0, "auto": 0, "bad": 0, "clicks": 0}
        errs = []
        lab = []
        for doc0, spec, truth in stores:
            doc = replace_doc(spec, doc0, PlacementRules(recheck_cost=recheck, wide_m=wide))
            tot["pieces"] += len(doc["pieces"])
            tot["auto"] += sum(d["status"] == "placed" for d in doc["pieces"])
            tot["clicks"] += click_stand_in(doc, truth, spec, 0, rechain=False)[0]
            sc = score_labels(doc, truth)
            tot["bad"] += len(sc["misplaced_pieces"])
            errs.append(sc["pos_err_m"])
            lab.append(sc["labelled_frac"])
        print(
            f"{recheck:7.2f} {wide:5.1f}  | {tot['pieces']:6d} {tot['auto']:10d} {tot['bad']:10d}"
            f" {tot['clicks']:7d} | {np.mean(lab):8.3f} "
            + "  ".join(
                f"{e.get('mean', float('nan')):.3f}/{e.get('p90', 0):.2f}/{e.get('max', 0):.2f}"
                for e in errs
            )
        )


if __name__ == "__main__":
    main()
