"""How much of a model's dwell error on held-out sessions is the heads' seed?

    python -m worker.sweeps.head_seeds --data STORE --labels K7/labels --labels K7/labels-exact \
        --cache K7/cache --seeds 0,1,2,3 [--json OUT]

Each ``--labels`` folder holds an EgoCart ``train_set/`` (what `egocart bench onboarding --keep`
keeps: ``labels`` from the placed pieces, ``labels-exact`` the same frames with their exact
poses). Every one is trained once per heads' seed (``TrainConfig.head_seed``: initialisation,
projection and batch order; the frozen-backbone features and their augmentations stay those of
seed 0, read from ``--cache``), then localizes the store's held-out shopper sessions as the bench
does (``evaluate_sessions``, 3 sampled frames/s). It prints each session's dwell error per seed
and the spread over seeds, so a difference between two label sets can be told from the noise of
one training run.

Why (2026-12-21): on `make demo`'s store one session's dwell error went from 2.56 % to 11.28 %
between two placements of the same mapping whose labels differed in a few pieces, while the
exact-pose model gave 2.05 % both times. Nothing is chosen from it.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

import click
import numpy as np


@click.command()
@click.option(
    "--data", type=click.Path(path_type=Path, file_okay=False, exists=True), required=True
)
@click.option(
    "--labels", "label_dirs", multiple=True, required=True,
    type=click.Path(path_type=Path, file_okay=False, exists=True),
)  # fmt: skip
@click.option("--cache", type=click.Path(path_type=Path, file_okay=False), default=None)
@click.option("--seeds", default="0,1,2", show_default=True)
@click.option("--sessions", "n_sessions", default=5, show_default=True)
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
def main(
    data: Path,
    label_dirs: tuple[Path, ...],
    cache: Path | None,
    seeds: str,
    n_sessions: int,
    json_out: Path | None,
) -> None:
    from backend.domain.spec import StoreSpec
    from worker.localize.bench import evaluate_sessions
    from worker.localize.dataset import find_split, load_egocart_split
    from worker.train.trainer import TrainConfig, train_store_model

    spec = StoreSpec.load(data / "store.json")
    out: dict[str, Any] = {}
    for labels in label_dirs:
        frames = load_egocart_split(find_split(labels, "train_set"), len(spec.zones))
        per_seed = []
        for seed in (int(s) for s in seeds.split(",")):
            with tempfile.TemporaryDirectory(prefix="egocart-seed-") as tmp:
                t0 = time.perf_counter()
                cfg = TrainConfig(head_seed=seed, cache_dir=cache)
                train_store_model(spec, frames, Path(tmp), cfg)
                train_s = time.perf_counter() - t0
                res = evaluate_sessions(data, Path(tmp), 3.0, n_sessions)
            rows = res.get("sessions", [])
            d = [round(float(s["dwell_error_pct"]), 2) for s in rows]
            per_seed.append(
                {"seed": seed, "dwell_error_pct": d, "sessions": [s["session"] for s in rows],
                 "zone_acc_pct": [round(float(s["zone_acc_pct"]), 1) for s in rows],
                 "train_s": round(train_s, 1)}
            )  # fmt: skip
            print(
                f"{labels} seed {seed}: {' / '.join(f'{x:.2f}' for x in d)} %"
                f" (mean {np.mean(d):.2f}, worst {np.max(d):.2f}; trained in {train_s:.0f} s)",
                flush=True,
            )
        D = np.array([r["dwell_error_pct"] for r in per_seed])
        summary = {
            "per_session_mean": np.round(D.mean(0), 2).tolist(),
            "per_session_min": np.round(D.min(0), 2).tolist(),
            "per_session_max": np.round(D.max(0), 2).tolist(),
            "mean_over_seeds_of_mean": round(float(D.mean()), 2),
            "mean_of_worst": round(float(D.max(1).mean()), 2),
        }
        print(f"{labels}: {json.dumps(summary)}", flush=True)
        out[str(labels)] = {"seeds": per_seed, **summary}
    if json_out:
        json_out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
