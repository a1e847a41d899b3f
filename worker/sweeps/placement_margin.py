"""Sweep of the placement's look-alike test (margin over the best pose a metre away), with the
admin's clicks followed by the chained search again, on pieces `egocart map` already reconstructed.

    python -m worker.sweeps.placement_margin --placement P.json --data STORE [--placement ... --data ...]

P.json is a placement file kept by `egocart bench onboarding --data STORE --keep DIR`. Every setting
places every run from scratch (`place_run`, no SfM), then the bench's admin stand-in clicks each
piece left waiting, in time order, and after each click the later pieces of its run are searched
again chained from it (`rechain_after`, what the store page does); the labels are scored against
the store's hidden ground truth (`worker.sim.truth`).

Settings: ``alternatives`` = how many poses more than a metre from the best are refined before the
margin is taken (0: the coarse cost of the first one, the rule before this sweep), and the least
margin that places a piece without the admin.

Use it on validation stores only (the egocart layout's two tours); the held-out check is a layout
it never saw (crosswise), reported in docs/onboarding.md.
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path
from typing import Any

import click

from backend.domain.planfit import PlacementRules
from backend.domain.spec import StoreSpec
from worker.sweeps.chain_placement import only_runs, placement_and_store_options, replace_doc

INF = float("inf")

SETTINGS: list[tuple[int, float, float, float | None]] = [
    # (alternatives refined, least margin, chained searches wider than this refine them too,
    #  the chained search again after each click from admin pieces at least this long, None: not
    #  at all). When this was chosen a whole-floor search took 10-20 s here and a chained one
    #  1-3 s, so each setting cost minutes: few settings, one validation run. (Since the
    #  search's fast path, 2026-12-20 evening: about 0.3 s and 0.07 s.)
    (0, 0.04, INF, None),  # the rules before this sweep
    (0, 0.04, INF, 0.0),  # + the chained search again after each click
    (0, 0.04, INF, 2.0),  # ... from admin pieces at least 2 m long
    (4, 0.04, INF, 2.0),  # + refined alternatives for the whole-floor search
]
_PLACED: dict[tuple[int, int, float, float], dict[str, Any]] = {}


def run_setting(
    stores: list[tuple[dict[str, Any], StoreSpec, dict[str, Any]]],
    alternatives: int,
    min_margin: float,
    fair_radius_m: float,
    rechain_min_path_m: float | None,
) -> dict[str, Any]:
    from worker.mapping.bench import click_stand_in

    tot: dict[str, Any] = {"pieces": 0, "by_search": 0, "misplaced": 0, "clicks": 0}
    tot.update({"rechained": 0, "errors": [], "labelled": [], "misplaced_ids": []})
    rules = PlacementRules(
        min_margin=min_margin, alternatives=alternatives, fair_radius_m=fair_radius_m,
        rechain_min_path_m=rechain_min_path_m or 0.0,
    )  # fmt: skip
    for i, (doc0, spec, truth) in enumerate(stores):
        key = (i, alternatives, min_margin, fair_radius_m)
        if key not in _PLACED:  # the same placement rules: placed once, clicked per setting
            _PLACED[key] = replace_doc(spec, doc0, rules)
        doc = copy.deepcopy(_PLACED[key])
        tot["pieces"] += len(doc["pieces"])
        tot["by_search"] += sum(d["status"] == "placed" for d in doc["pieces"])
        clicks, again = click_stand_in(
            doc, truth, spec, 0, rechain=rechain_min_path_m is not None, rules=rules
        )
        add_scores(tot, doc, truth, clicks, again)
    return tot


def add_scores(
    tot: dict[str, Any], doc: dict[str, Any], truth: dict[str, Any], clicks: int, again: list[str]
) -> None:
    """Add one store's clicks, re-chained pieces and label scores to a sweep row's totals."""
    from worker.mapping.bench import score_labels

    tot["clicks"] += clicks
    tot["rechained"] += len(again)
    sc = score_labels(doc, truth)
    tot["misplaced"] += len(sc["misplaced_pieces"])
    tot["misplaced_ids"] += [m["piece"] for m in sc["misplaced_pieces"]]
    tot["errors"].append(sc["pos_err_m"])
    tot["labelled"].append(sc["labelled_frac"])
    tot.setdefault("headings", []).append(
        {**sc["heading_err_deg"], "off_30_pct": sc["heading_off_30_pct"]}
    )


@click.command()
@placement_and_store_options
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
def main(
    placements: tuple[Path, ...], datas: tuple[Path, ...], runs: str, json_out: Path | None
) -> None:
    from worker.mapping.bench import add_scans
    from worker.sim.truth import mapping_truth

    stores = []
    for p, d in zip(placements, datas, strict=True):
        spec = StoreSpec.load(d / "store.json")
        doc = only_runs(json.loads(p.read_text()), runs)
        add_scans(doc, spec)  # a file from before scans were kept: once, for every setting
        stores.append((doc, spec, mapping_truth(d)))
    rows = []
    print(
        "alts  margin  fair r  rechain from (m) | pieces  by search  misplaced  clicks  rechained |"
        " pos mean/p90/max"
    )
    for alternatives, min_margin, fair_radius_m, rechain in SETTINGS:
        t0 = time.perf_counter()
        tot = run_setting(stores, alternatives, min_margin, fair_radius_m, rechain)
        tot["seconds"] = round(time.perf_counter() - t0, 1)
        rows.append(
            {"alternatives": alternatives, "min_margin": min_margin,
             "fair_radius_m": fair_radius_m, "rechain": rechain, **tot}
        )  # fmt: skip
        print(
            f"{alternatives:4d} {min_margin:7.2f} {fair_radius_m:7.1f} {rechain!s:>17} |"
            f" {tot['pieces']:6d} {tot['by_search']:10d} {tot['misplaced']:10d}"
            f" {tot['clicks']:7d} {tot['rechained']:10d} | "
            + "  ".join(
                f"{e.get('mean', float('nan')):.3f}/{e.get('p90', 0):.2f}/{e.get('max', 0):.2f}"
                for e in tot["errors"]
            )
            + f"  ({tot['seconds']} s) misplaced: {', '.join(tot['misplaced_ids']) or '-'}",
            flush=True,
        )
    if json_out:
        json_out.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
