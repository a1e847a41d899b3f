"""Sweep of when a chained placement is trusted, on pieces `egocart map` already reconstructed.

    python -m worker.sweeps.chain_trust --placement P.json --data STORE [--placement ... --data ...]

P.json is a placement file kept by `egocart bench onboarding --data STORE --keep DIR`. Every
setting places every run from scratch (`place_run`, no SfM); the bench's admin stand-in then clicks
each piece left waiting, in time order, each click followed by the chained search again over its
run (`rechain_after`, what the store page does); the labels are scored against the store's hidden
ground truth (`worker.sim.truth`).

Why (2026-12-21): on the crosswise layout, held out, a piece chained across a 4.3 s gap was
searched 6 m around its anchor with any heading, passed the look-alike test with a coarse margin of
0.041 (threshold 0.04) and landed in the neighbouring aisle, and four pieces chained from it
followed. Its anchor had fitted the plan poorly (cost 0.136). The rules swept:

* ``fair_radius_m``: a chained search wider than this refines its look-alike alternatives before
  the margin is taken, as the whole-floor search does (before this sweep only the whole floor
  did; 4 m was chosen);
* ``anchor_max_cost``: a placed piece whose own fit costs more than this is no anchor; the next
  pieces chain from the last piece that fits well, across the longer gap, or search the floor;
* ``wide_fair_radius_m``: the same as ``fair_radius_m`` for the second look (the search 2 m wider
  when the fit near the anchor is poor), which used to share ``fair_radius_m``.

Use it on validation stores only (the egocart layout's two tours). The held-out figures in
docs/onboarding.md are the crosswise layout's tours and a random layout's (seed 11), placed once
with the chosen rules.
"""

from __future__ import annotations

import copy
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import click

from backend.domain.planfit import RULES, PlacementRules
from backend.domain.spec import StoreSpec
from worker.sweeps.chain_placement import only_runs, placement_and_store_options, replace_doc
from worker.sweeps.placement_margin import add_scores

INF = float("inf")
SETTINGS: list[tuple[float, float, float]] = [
    # (fair radius in m, anchor max cost, the second look's fair radius in m);
    # (inf, inf, inf) is the rule before this sweep
    (INF, INF, INF),
    (5.0, INF, 5.0),
    (4.0, INF, 4.0),
    (3.0, INF, 3.0),
    (2.0, INF, 2.0),
    (1.5, INF, 1.5),
    (1.0, INF, 1.0),
    (INF, 0.15, INF),
    (INF, 0.12, INF),
    (INF, 0.10, INF),
    (4.0, 0.12, 4.0),
    (3.0, 0.12, 3.0),
    # the second look always refines (for the crosswise piece train-01.66; not kept: the same on
    # validation, and .66 stayed misplaced)
    (4.0, INF, 0.0),
]


def run_rules(
    stores: list[tuple[dict[str, Any], StoreSpec, dict[str, Any]]], rules: PlacementRules
) -> dict[str, Any]:
    """Place every store's runs with ``rules``, click what waits, score the labels."""
    from worker.mapping.bench import click_stand_in, score_labels

    tot: dict[str, Any] = {"pieces": 0, "by_search": 0, "misplaced": 0, "clicks": 0}
    tot.update({"rechained": 0, "errors": [], "labelled": [], "misplaced_ids": []})
    tot.update({"longest_clicks": 0, "longest_misplaced_ids": []})
    for doc0, spec, truth in stores:
        placed = replace_doc(spec, doc0, rules)  # a copy: doc0 stays as read
        tot["pieces"] += len(placed["pieces"])
        tot["by_search"] += sum(d["status"] == "placed" for d in placed["pieces"])
        doc = copy.deepcopy(placed)
        clicks, again = click_stand_in(doc, truth, spec, 0, rechain=True, rules=rules)
        add_scores(tot, doc, truth, clicks, again)
        # an admin who always clicks the longest waiting piece next (the backward walk places
        # the pieces before it): the bench's ``longest_first``
        longest = placed  # not needed after this
        clicks, _ = click_stand_in(longest, truth, spec, 0, rules=rules, order="longest")
        tot["longest_clicks"] += clicks
        bad = score_labels(longest, truth)["misplaced_pieces"]
        tot["longest_misplaced_ids"] += [m["piece"] for m in bad]
    return tot


@click.command()
@placement_and_store_options
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
@click.option(
    "--setting", "only", multiple=True, metavar="FAIR:ANCHOR[:WIDE]",
    help="Only these settings (e.g. inf:inf:inf 4:inf:0; WIDE defaults to FAIR): a held-out "
    "store is placed with the rule before and the chosen one, never swept.",
)  # fmt: skip
def main(
    placements: tuple[Path, ...],
    datas: tuple[Path, ...],
    runs: str,
    json_out: Path | None,
    only: tuple[str, ...],
) -> None:
    from worker.mapping.bench import add_scans
    from worker.sim.truth import mapping_truth

    stores = []
    for p, d in zip(placements, datas, strict=True):
        spec = StoreSpec.load(d / "store.json")
        doc = only_runs(json.loads(p.read_text()), runs)
        add_scans(doc, spec)
        stores.append((doc, spec, mapping_truth(d)))
    print(
        "fair r  anchor cost  2nd look r | pieces  by search  misplaced  clicks  rechained | labelled |"
        " pos mean/p90/max per store"
    )
    rows = []
    settings = SETTINGS
    if only:
        vals = [[float(v) for v in o.split(":")] for o in only]
        settings = [(v[0], v[1], v[2] if len(v) > 2 else v[0]) for v in vals]
    for fair, anchor_cost, wide_fair in settings:
        rules = replace(
            RULES, fair_radius_m=fair, anchor_max_cost=anchor_cost, wide_fair_radius_m=wide_fair
        )
        t0 = time.perf_counter()
        tot = run_rules(stores, rules)
        tot["seconds"] = round(time.perf_counter() - t0, 1)
        rows.append(
            {"fair_radius_m": fair, "anchor_max_cost": anchor_cost,
             "wide_fair_radius_m": wide_fair, **tot}
        )  # fmt: skip
        print(
            f"{fair:6.1f} {anchor_cost:12.2f} {wide_fair:11.1f} | {tot['pieces']:6d} {tot['by_search']:10d}"
            f" {tot['misplaced']:10d} {tot['clicks']:7d} {tot['rechained']:10d} | "
            + " ".join(f"{x:.3f}" for x in tot["labelled"])
            + " | "
            + "  ".join(
                f"{e.get('mean', float('nan')):.3f}/{e.get('p90', 0):.2f}/{e.get('max', 0):.2f}"
                for e in tot["errors"]
            )
            + f"  ({tot['seconds']} s) misplaced: {', '.join(tot['misplaced_ids']) or '-'}"
            + f" | longest first: {tot['longest_clicks']} clicks, misplaced:"
            f" {', '.join(tot['longest_misplaced_ids']) or '-'}",
            flush=True,
        )
    if json_out:
        json_out.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
