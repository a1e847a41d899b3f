"""Does a piece's camera heading agree with its own direction of travel? A check with no ground
truth, judged against it.

    python -m worker.sweeps.heading_travel --placement K7/placement.json --data S7 [--json OUT]

A cart's camera looks where the cart rolls, so on a right path the angle between the camera's
heading and the path's direction (``backend.domain.placement.heading_vs_travel_deg``) is small
wherever the cart moves, whatever the placement (a rotation turns both). This prints that angle
on the hidden true paths (what a right piece looks like: turns while rolling), then per piece of
the placement file its median over the piece's moving keyframes beside the piece's true heading
and position error after placement (placed pieces only), and for each threshold how many pieces
and labelled keyframes it would flag, and how many of them are really more than 30 deg off.

Why (2026-12-21): on `make demo`'s store (egocart layout, seed 7, validation) 572 labelled frames
were more than 30 deg off in heading; one piece of them, `trip-00.3` (27.6 s, chained, 0.27 m off),
had SfM's camera heading 57 deg away from its own direction of travel. Use it on validation
stores only.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click
import numpy as np

from backend.domain.placement import heading_vs_travel_deg, piece_from_doc
from worker.mapping.bench import piece_true_error

THRESHOLDS = (20.0, 30.0, 45.0, 60.0)


def piece_rows(
    doc: dict[str, Any], truth: dict[str, dict[str, np.ndarray]]
) -> list[dict[str, Any]]:
    rows = []
    for d in doc["pieces"]:
        p = piece_from_doc(d)
        off = heading_vs_travel_deg(p.xy, p.uv)
        moving = np.isfinite(off)
        row: dict[str, Any] = {
            "piece": d["id"],
            "keyframes": len(p.frames),
            "span_s": d["span_s"],
            "moving": int(moving.sum()),
            "offset_median_deg": round(float(np.median(off[moving])), 1) if moving.any() else None,
            "offset_p90_deg": round(float(np.percentile(off[moving], 90)), 1)
            if moving.any()
            else None,
            "placed": d.get("placement") is not None,
            "method": (d.get("placement") or {}).get("method"),
        }
        if d.get("placement") is not None:
            pos_m, heading_deg = piece_true_error(d, truth)
            row["true_heading_err_deg"] = round(heading_deg, 1)
            row["true_pos_err_m"] = round(pos_m, 2)
        rows.append(row)
    return rows


@click.command()
@click.option(
    "--placement", type=click.Path(path_type=Path, dir_okay=False, exists=True), required=True
)
@click.option(
    "--data", type=click.Path(path_type=Path, file_okay=False, exists=True), required=True
)
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
def main(placement: Path, data: Path, json_out: Path | None) -> None:
    from worker.sim.truth import mapping_truth

    doc = json.loads(placement.read_text())
    truth = mapping_truth(data)
    # what right paths give: the true path at the same keyframes
    true_off = []
    for d in doc["pieces"]:
        g = truth[d["run_id"]]
        f = np.minimum(np.asarray(d["frames"]), len(g["x"]) - 1)
        o = heading_vs_travel_deg(np.c_[g["x"][f], g["y"][f]], np.c_[g["u"][f], g["v"][f]])
        true_off.append(o[np.isfinite(o)])
    t_all = np.concatenate(true_off)
    pct = {q: round(float(np.percentile(t_all, q)), 1) for q in (50, 90, 99, 99.9)}
    print(
        f"true paths, {len(t_all)} moving keyframes: heading vs travel percentiles {pct}, max {t_all.max():.1f}"
    )
    rows = piece_rows(doc, truth)
    placed = [r for r in rows if r["placed"] and r["offset_median_deg"] is not None]
    wrong = {r["piece"] for r in placed if r["true_heading_err_deg"] > 30}
    print(f"placed pieces {len(placed)}, truly > 30 deg off in heading (median): {sorted(wrong)}")
    out: dict[str, Any] = {"true_percentiles": pct, "thresholds": []}
    for th in THRESHOLDS:
        flagged = [r for r in placed if r["offset_median_deg"] > th]
        ids = {r["piece"] for r in flagged}
        line = {
            "threshold_deg": th,
            "flagged": len(flagged),
            "flagged_keyframes": sum(r["keyframes"] for r in flagged),
            "flagged_truly_wrong": len(ids & wrong),
            "wrong_missed": sorted(wrong - ids),
            "flagged_right": sorted(ids - wrong),
        }
        out["thresholds"].append(line)
        print(json.dumps(line))
    worst = sorted(placed, key=lambda r: -r["offset_median_deg"])[:25]
    for r in worst:
        print(
            f"{r['piece']:14s} {r['keyframes']:4d} kf {r['span_s']}  offset median {r['offset_median_deg']:6.1f}"
            f" p90 {r['offset_p90_deg']:6.1f} | true heading {r['true_heading_err_deg']:6.1f} deg,"
            f" pos {r['true_pos_err_m']:.2f} m ({r['method']})"
        )
    out["pieces"] = rows
    if json_out:
        json_out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
