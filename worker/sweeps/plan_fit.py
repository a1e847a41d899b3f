"""Sweep of the "is this mapping video of this store?" test, on pieces `egocart map` reconstructed.

    python -m worker.sweeps.plan_fit --placement P.json --data STORE [...] [--other-layout random:3 ...]

For each kept placement file (`egocart bench onboarding --data STORE --keep DIR`), its pieces are
placed from scratch (as the `map` job places them; the kept file also holds the bench's clicks) on
its own store's plan and on every other store's plan (the other ``--data``
stores, and ``--other-layout NAME:SEED`` plans drawn from the layout family, no rendering needed),
as if the video had been uploaded to the wrong store, and the share of its keyframes that fit the
plan (`backend.domain.planfit.plan_fit`) is printed for each. Pick the least share
that a video of this store must reach between the two groups. Validation stores only.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from backend.domain.planfit import plan_fit
from backend.domain.spec import StoreSpec
from worker.sweeps.chain_placement import only_runs, placement_and_store_options, replace_doc


@click.command()
@placement_and_store_options
@click.option("--other-layout", "others", multiple=True, help="NAME:SEED of a plan to try too.")
@click.option(
    "--min-keyframes", default=0, show_default=True,
    help="Only pieces this long, on every plan (a whole-floor search per piece and plan).",
)  # fmt: skip
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
def main(
    placements: tuple[Path, ...], datas: tuple[Path, ...], runs: str, others: tuple[str, ...],
    min_keyframes: int, json_out: Path | None,
) -> None:  # fmt: skip
    from worker.mapping.bench import add_scans
    from worker.sim.store import build_store

    docs: list[tuple[str, dict[str, Any], StoreSpec]] = []
    for p, d in zip(placements, datas, strict=True):
        spec = StoreSpec.load(d / "store.json")
        doc = only_runs(json.loads(p.read_text()), runs)
        add_scans(doc, spec)
        docs.append((str(d), doc, spec))
    plans: list[tuple[str, StoreSpec]] = [(name, spec) for name, _doc, spec in docs]
    for o in others:
        layout, seed = o.split(":")
        plans.append((o, build_store(layout, int(seed))[0]))
    rows = []
    for name, doc, own in docs:
        for run in doc["runs"]:
            one = {
                **doc,
                "runs": [run],
                "pieces": [
                    q
                    for q in doc["pieces"]
                    if q["run_id"] == run["run_id"] and len(q["frames"]) >= min_keyframes
                ],
            }
            for plan_name, spec in plans:
                placed = replace_doc(spec, one)
                fit = plan_fit(placed)
                rows.append({"video": f"{name}:{run['run_id']}", "plan": plan_name,
                             "own": spec is own, **fit})  # fmt: skip
                print(f"{rows[-1]['video']:40s} on {plan_name:24s} own={spec is own!s:5s} "
                      f"fit {fit['share']} placed {fit['placed_share']} of {fit['keyframes']} keyframes", flush=True)  # fmt: skip
    if json_out:
        json_out.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
