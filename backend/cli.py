"""`egocart`: one command for every process and tool; subcommands import lazily.

backend/ must never import torch or cv2 at import time, so commands that live in
worker/ (simulator, training, benchmarks) are named here by import path and loaded
only when invoked.
"""

from __future__ import annotations

import importlib

import click

# name -> (import path "module:attribute", one-line help shown without importing)
COMMANDS: dict[str, tuple[str, str]] = {
    "serve": ("backend.commands:serve", "Run the API (and the built frontend)."),
    "worker": ("backend.commands:worker", "Run a worker that claims and runs jobs."),
    "migrate": ("backend.commands:migrate", "Upgrade the metadata DB to the newest schema."),
    "demo": ("backend.commands:demo", "Prepare the demo store, its model and data, then serve."),
    "create-admin": ("backend.commands:create_admin", "Create the first admin account."),
    "demo-store": ("worker.sim.cli:demo_store", "Generate the synthetic demo supermarket."),
    "train": ("worker.train.cli:train", "Train a store's localization model."),
    "localize": ("worker.localize.cli:localize", "Localize one video file offline."),
    "map": (
        "worker.mapping.cli:map_group",
        "Label mapping videos without poses (SfM + depth + floor plan), then accept.",
    ),
    "bench": ("backend.cli:bench", "Benchmarks that print ratios against a baseline."),
}

BENCHES: dict[str, tuple[str, str]] = {
    "render": ("worker.sim.bench:bench_render", "Renderer frames/s vs a naive per-pixel loop."),
    "localization": (
        "worker.localize.bench:bench_localization",
        "Thesis-style localization table (Table 6.2) per condition.",
    ),
    "calibration": (
        "worker.localize.bench:bench_calibration",
        "Zone-confidence calibration (ECE) on held-out runs; writes the reliability diagram.",
    ),
    "backbone": (
        "worker.localize.bench:bench_backbone",
        "Feature extractor frames/s: fused forward vs the package's own.",
    ),
    "features": (
        "worker.train.bench:bench_features",
        "Training's feature pass: frame loader alone, backbone alone, both as the trainer runs them.",
    ),
    "analytics": ("backend.analytics.bench:bench_analytics", "Analytics latency vs pandas."),
    "load": ("backend.loadtest.bench:bench_load", "Concurrent dashboard users and uploads."),
    "first-paint": (
        "backend.loadtest.first_paint:bench_first_paint",
        "Dashboard first paint after sign-in (Chromium) vs the same API calls alone.",
    ),
    "throughput": (
        "worker.throughput:bench_throughput",
        "Localize-job wall time per video minute, per stage, idle and beside a CPU hog.",
    ),
    "job-start": (
        "worker.jobstart:bench_jobstart",
        "Per-job start cost: children forked from a pre-imported server vs fresh interpreters.",
    ),
    "onboarding": (
        "worker.mapping.bench:bench_onboarding",
        "Labels from mapping videos (no poses) vs hidden ground truth.",
    ),
    "sfm": (
        "worker.mapping.sfm_bench:bench_sfm",
        "Mapping seconds per stage (keyframes, SIFT, matching, mapping) for SfM settings vs the "
        "product's, with the pieces' error against ground truth.",
    ),
    "map-cores": (
        "worker.mapping.cores_bench:bench_map_cores",
        "Mapping wall time with the cores shared out as slots x threads per job, same pieces.",
    ),
    "clicks": (
        "worker.mapping.click_bench:bench_clicks",
        "An admin's clicks on the store page through the API vs the same function in process.",
    ),
    "placement": (
        "worker.mapping.placement_bench:bench_placement",
        "Placement search seconds: the fast cost path vs plain per-point lookups, same poses.",
    ),
}


class LazyGroup(click.Group):
    """A click group whose subcommands are imported on first use."""

    def __init__(self, *args: object, lazy: dict[str, tuple[str, str]], **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.lazy = lazy

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(self.lazy))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in self.commands:
            return self.commands[cmd_name]
        if cmd_name not in self.lazy:
            return None
        target, _help = self.lazy[cmd_name]
        module, attr = target.split(":")
        cmd = getattr(importlib.import_module(module), attr)
        if not isinstance(cmd, click.Command):
            raise click.ClickException(f"{target} is not a click command")
        return cmd

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, self.lazy[name][1]) for name in sorted(self.lazy)]
        rows += [(n, c.get_short_help_str()) for n, c in sorted(self.commands.items())]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


@click.group(cls=LazyGroup, lazy=COMMANDS, context_settings={"help_option_names": ["-h", "--help"]})
def main() -> None:
    """EgoCart Analytics: retail analytics from shopping-cart cameras."""


@click.group(cls=LazyGroup, lazy=BENCHES)
def bench() -> None:
    """Benchmarks: each prints figures against a baseline measured in the same run."""


if __name__ == "__main__":
    main()
