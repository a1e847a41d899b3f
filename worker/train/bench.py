"""`egocart bench features`: where the training's feature pass spends its time.

The accept job's training first runs the frozen backbone over every labelled frame and its
augmented copies (``worker.train.trainer.extract_features``): a thread reads, augments and
preprocesses the next batch while the backbone runs on this one. On `make demo`'s store that
pass ran at half the backbone's own speed (2026-12-21: 67.7 passes/s against 134 frames/s).
This bench times, in one process and in turns, on the same frames:

* **loader**: the batches read, augmented and preprocessed on one thread, nothing else running;
* **backbone**: the backbone on those same batches, nothing else running;
* **together**: the trainer's own pass (loader thread beside the backbone).

``together / (loader + backbone)`` is 1.0 when nothing overlaps, and
``together / max(loader, backbone)`` 1.0 when the overlap is perfect.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import click
import numpy as np


@click.command("features")
@click.option(
    "--data", type=click.Path(path_type=Path, file_okay=False, exists=True), required=True,
    help="A store folder with a train_set/ (a generated store, or an accept's labels).",
)  # fmt: skip
@click.option("--frames", "n_frames", default=640, show_default=True)
@click.option("--rounds", default=2, show_default=True)
@click.option("--threads", default=2, show_default=True, help="torch threads (the trainer's 2).")
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
def bench_features(
    data: Path, n_frames: int, rounds: int, threads: int, json_out: Path | None
) -> None:
    """The training's feature pass: loader alone, backbone alone, both as the trainer runs them."""
    import torch

    from worker.localize.backbone import DEFAULT_INPUT_HW, FeatureExtractor
    from worker.localize.dataset import find_split, load_egocart_split
    from worker.train.trainer import TrainConfig, extract_features, load_batch

    torch.set_num_threads(threads)
    frames = load_egocart_split(find_split(data, "train_set"))
    frames = frames.subset(np.arange(min(n_frames, len(frames))))
    cfg = TrainConfig()
    copies, hw, bs = cfg.augment_copies, DEFAULT_INPUT_HW, 64
    extractor = FeatureExtractor()
    n = len(frames)
    passes = n * (1 + copies)
    rows: list[dict[str, float]] = []
    load0 = os.getloadavg()[0]
    for _ in range(rounds):
        rng = np.random.default_rng(cfg.seed)
        t0 = time.perf_counter()
        batches = [load_batch(frames, s, bs, copies, hw, rng)[1] for s in range(0, n, bs)]
        t_load = time.perf_counter() - t0
        t0 = time.perf_counter()
        with torch.inference_mode():
            alone = [extractor(x).numpy().astype(np.float16) for x in batches]
        t_back = time.perf_counter() - t0
        del batches
        t0 = time.perf_counter()
        clean, aug = extract_features(
            extractor, frames, copies, hw, np.random.default_rng(cfg.seed), lambda *_: None, bs
        )
        t_both = time.perf_counter() - t0
        # the same features either way: each batch is its frames, then their copies
        m = [min(bs, n - s) for s in range(0, n, bs)]
        same = bool(
            np.array_equal(np.concatenate([a[:k] for a, k in zip(alone, m, strict=True)]), clean)
            and np.array_equal(np.concatenate([a[k:] for a, k in zip(alone, m, strict=True)]), aug)
        )
        rows.append({"loader_s": t_load, "backbone_s": t_back, "together_s": t_both, "same": same})
    med = {
        k: float(np.median([r[k] for r in rows])) for k in ("loader_s", "backbone_s", "together_s")
    }
    out: dict[str, Any] = {
        "frames": n,
        "passes": passes,
        "threads": threads,
        "rounds": rounds,
        **{k: round(v, 2) for k, v in med.items()},
        "loader_ms_per_frame": round(1000 * med["loader_s"] / n, 2),
        "backbone_passes_per_s": round(passes / med["backbone_s"], 1),
        "together_passes_per_s": round(passes / med["together_s"], 1),
        "together_over_sum": round(med["together_s"] / (med["loader_s"] + med["backbone_s"]), 2),
        "together_over_max": round(med["together_s"] / max(med["loader_s"], med["backbone_s"]), 2),
        "same_features": all(r["same"] for r in rows),
        "load": [round(load0, 2), round(os.getloadavg()[0], 2)],
    }
    click.echo(json.dumps(out, indent=1))
    if json_out:
        json_out.write_text(json.dumps(out, indent=1) + "\n")
