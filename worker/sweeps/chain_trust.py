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

Second round (2026-12-21, later): on the random layout of seed 11 (held out the session before,
validation since), 9 of 124 pieces were misplaced, and 8 of them were pieces whose path from SfM
is itself wrong (a best rigid fit to the truth leaves 0.3-1.1 m) or pieces chained from one. The
rules swept, with ``--setting name=value`` (``--lineage`` writes every placed piece's anchor, gap,
search radius, fit and true error, ``lineage_rows``):

* ``points_max_residual_m``: admin points that the piece's path fits worse than this place
  nothing, and no chain places that piece (0.5 m was chosen);
* ``max_gap_sum_s``: a chain re-made after a click stops once its gaps add up to this (worse);
* ``search_conflict_m``: a chain re-made after a click stops at a piece the whole-floor search
  placed more than this far from the chained pose (no change).

Third round (2026-12-21, session 3): all 10 mapping videos of the egocart layout (seed 7, `make
demo`'s store: 4 tours and 6 shopper-like trips, 367 pieces) left 6 pieces 1.2-3.8 m off, in three
chains. The first piece of each was chained at a cost of 0.13-0.19 after the second look (its
margin 0.05-0.17 passed), where 292 of the 299 right chained pieces cost 0.12 or less. The rule
swept:

* ``chain_max_cost``: a chained pose that still costs more than this after the second look waits
  for the admin, whatever its margin (0.12 was chosen: 0 misplaced, 159 clicks instead of 135).

Fourth round (2026-12-22): the random layout of seed 15 (held out the session before, validation
since), all 10 mapping videos, 408 pieces: 2 misplaced. One, `train-01.39`, a 22 m stretch of the
back corridor chained across a 1.9 s gap, lay 2.8 m along the corridor from the truth at a refined
cost of 0.0604 against 0.0602 there (found with `worker.sweeps.label_blame`: its labels cost a
held-out session 6 frames). The rule swept:

* ``tie_cost``: of a chained search's refined poses within this of the cheapest, the one nearest
  where the anchor ended (``planfit.tie_pose``); 0.005 was chosen (0.002 the same, 0.01 also 1
  misplaced with 0.4 points fewer frames labelled).

Use it on validation stores only: the egocart layout's two tours, since the second round the
seed-11 random layout's, since the third the egocart layout's 10 videos and the seed-12 layout's
tours. The held-out figures in docs/onboarding.md are the crosswise layout's tours and a random
layout's (seed 11) for the first round, a random layout's (seed 12) for the second and seed 13's
for the third, placed once with the rule before and the chosen one.
"""

from __future__ import annotations

import copy
import json
import time
from dataclasses import asdict, fields, replace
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


def _positional(fair: float, anchor_cost: float, wide_fair: float) -> dict[str, Any]:
    return {
        "fair_radius_m": fair, "anchor_max_cost": anchor_cost, "wide_fair_radius_m": wide_fair
    }  # fmt: skip


def parse_setting(text: str) -> dict[str, Any]:
    """A setting as given on the command line: ``FAIR:ANCHOR[:WIDE]`` (the three radii and costs
    of ``SETTINGS``; WIDE defaults to FAIR), or ``name=value,...`` over any ``PlacementRules``
    field (``product``: the product's rules unchanged)."""
    if text == "product":
        return {}
    if "=" not in text:
        v = [float(x) for x in text.split(":")]
        return _positional(v[0], v[1], v[2] if len(v) > 2 else v[0])
    kinds = {f.name: int if f.type in (int, "int") else float for f in fields(PlacementRules)}
    out: dict[str, Any] = {}
    for part in text.split(","):
        name, _, val = (x.strip() for x in part.partition("="))
        if name not in kinds:
            raise click.BadParameter(f"no placement rule {name!r} (one of {sorted(kinds)})")
        out[name] = kinds[name](float(val))
    return out


def run_rules(
    stores: list[tuple[dict[str, Any], StoreSpec, dict[str, Any]]],
    rules: PlacementRules,
    lineage: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """Place every store's runs with ``rules``, click what waits, score the labels; the rows of
    ``lineage_rows`` after the time-order clicks are appended to ``lineage`` when given."""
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
        if lineage is not None:
            lineage += lineage_rows(doc, truth)
        # an admin who always clicks the longest waiting piece next (the backward walk places
        # the pieces before it): the bench's ``longest_first``
        longest = placed  # not needed after this
        clicks, _ = click_stand_in(longest, truth, spec, 0, rules=rules, order="longest")
        tot["longest_clicks"] += clicks
        bad = score_labels(longest, truth)["misplaced_pieces"]
        tot["longest_misplaced_ids"] += [m["piece"] for m in bad]
    return tot


def lineage_rows(doc: dict[str, Any], truth: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per placed piece of ``doc`` (after the clicks), in time order per run: how it was
    placed, what it was chained from, the gap and the search radius that gave it, its fit, and its
    true error (median over its keyframes) beside its anchor's: what tells a chain that went into
    the neighbouring aisle from one that did not."""
    import numpy as np

    from backend.domain.planfit import CHAIN_SPEED_MPS
    from worker.mapping.bench import piece_true_error
    from worker.mapping.doc import piece_from_doc

    fps = {r["run_id"]: float(r["fps"]) for r in doc["runs"]}
    by_id = {d["id"]: d for d in doc["pieces"]}

    def shape(d: dict[str, Any]) -> float:
        """Mean residual of the piece's best rigid fit to its true path: above a few
        decimetres its path from SfM is wrong, wherever it is placed."""
        p = piece_from_doc(d)
        g = truth[d["run_id"]]
        f = np.minimum(p.frames, len(g["x"]) - 1)
        Q = np.c_[g["x"][f], g["y"][f]]
        P, Q0 = p.xy - p.xy.mean(0), Q - Q.mean(0)
        U, _S, Vt = np.linalg.svd(Q0.T @ P)
        D = np.diag([1.0, float(np.sign(np.linalg.det(U @ Vt)) or 1.0)])
        return float(np.linalg.norm(P @ (U @ D @ Vt).T - Q0, axis=1).mean())

    rows: dict[str, dict[str, Any]] = {}
    for d in sorted(doc["pieces"], key=lambda d: (d["run_id"], int(d["frames"][0]))):
        pl = d.get("placement")
        if pl is not None:
            rows[d["id"]] = {
                "piece": d["id"], "keyframes": len(d["frames"]), "span_s": d["span_s"],
                "method": pl.get("method"), "cost": pl.get("cost"), "margin": pl.get("margin"),
                "residual_m": pl.get("residual_m"), "err_m": round(piece_true_error(d, truth)[0], 2),
                "shape_m": round(shape(d), 2),
            }  # fmt: skip

    def link(pid: str, seen: frozenset[str] = frozenset()) -> dict[str, Any]:
        row = rows[pid]
        if "links" in row:
            return row
        d = by_id[pid]
        src = d["placement"].get("chained_from")
        if not src or src not in rows or src in seen:
            row.update({"links": 0, "gap_sum_s": 0.0, "root": pid})
            return row
        up = link(src, seen | {pid})
        a = by_id[src]
        if row["method"] == "chain-back":
            gap = (int(a["frames"][0]) - int(d["frames"][-1])) / fps[d["run_id"]]
        else:
            gap = (int(d["frames"][0]) - int(a["frames"][-1])) / fps[d["run_id"]]
        gap = max(gap, 0.0)
        row.update(
            {
                "chained_from": src, "gap_s": round(gap, 2),
                "radius_m": round(0.4 + CHAIN_SPEED_MPS * gap, 2),
                "anchor_err_m": up["err_m"], "anchor_method": up["method"],
                "links": up["links"] + 1, "gap_sum_s": round(up["gap_sum_s"] + gap, 2),
                "root": up["root"],
            }
        )  # fmt: skip
        return row

    return [link(pid) for pid in rows]


@click.command()
@placement_and_store_options
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
@click.option(
    "--lineage", "lineage_out", type=click.Path(path_type=Path, dir_okay=False),
    help="CSV of every placed piece after the time-order clicks, per setting: method, anchor, "
    "gap, search radius, fit and true error (``lineage_rows``).",
)  # fmt: skip
@click.option(
    "--setting", "only", multiple=True, metavar="FAIR:ANCHOR[:WIDE] | NAME=VALUE,...",
    help="Only these settings (e.g. inf:inf:inf, 4:inf:0, product, or "
    "max_gap_sum_s=6,points_max_residual_m=0.5 over the product's rules): a held-out store is "
    "placed with the rule before and the chosen one, never swept.",
)  # fmt: skip
def main(
    placements: tuple[Path, ...],
    datas: tuple[Path, ...],
    runs: str,
    json_out: Path | None,
    lineage_out: Path | None,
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
        "setting | pieces  by search  misplaced  clicks  rechained | labelled | pos mean/p90/max per"
        " store | heading"
    )
    rows = []
    lineage: list[dict[str, Any]] = []
    settings = [parse_setting(o) for o in only] if only else [_positional(*v) for v in SETTINGS]
    for change in settings:
        rules = replace(RULES, **change)
        label = " ".join(f"{k}={v:g}" for k, v in change.items()) or "product"
        t0 = time.perf_counter()
        lin: list[dict[str, Any]] | None = [] if lineage_out else None
        tot = run_rules(stores, rules, lin)
        for r in lin or []:
            lineage.append({"setting": label, **r})
        tot["seconds"] = round(time.perf_counter() - t0, 1)
        rows.append({**asdict(rules), **tot})
        print(
            f"{label} | {tot['pieces']:6d} {tot['by_search']:10d}"
            f" {tot['misplaced']:10d} {tot['clicks']:7d} {tot['rechained']:10d} | "
            + " ".join(f"{x:.3f}" for x in tot["labelled"])
            + " | "
            + "  ".join(
                f"{e.get('mean', float('nan')):.3f}/{e.get('p90', 0):.2f}/{e.get('max', 0):.2f}"
                for e in tot["errors"]
            )
            + " | heading mean/p90, % > 30 deg: "
            + "  ".join(
                f"{h.get('mean', float('nan')):.2f}/{h.get('p90', 0):.2f}, {h.get('off_30_pct')}"
                for h in tot.get("headings", [])
            )
            + f"  ({tot['seconds']} s) misplaced: {', '.join(tot['misplaced_ids']) or '-'}"
            + f" | longest first: {tot['longest_clicks']} clicks, misplaced:"
            f" {', '.join(tot['longest_misplaced_ids']) or '-'}",
            flush=True,
        )
    if json_out:
        json_out.write_text(json.dumps(rows, indent=1) + "\n")
    if lineage_out:
        import pandas as pd

        pd.DataFrame(lineage).to_csv(lineage_out, index=False)


if __name__ == "__main__":
    main()
