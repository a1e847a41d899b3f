"""`egocart demo-store`: generate the synthetic demo supermarket."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import click
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from worker.sim.generate import (
    PRESETS,
    generate,
    generate_sessions,
    is_current,
    is_current_but_tests,
)
from worker.sim.layouts import LAYOUT_NAMES

_LAYOUT = click.option(
    "--layout",
    type=click.Choice(LAYOUT_NAMES),
    default="egocart",
    show_default=True,
    help="Store plan: egocart (the EgoCart-like store), a named parametric layout, or random "
    "(a new plan drawn from the family with --seed).",
)


@click.group(name="demo-store")
def demo_store() -> None:
    """Generate the synthetic demo supermarket (EgoCart-like layout, frames, sessions)."""


@demo_store.command(name="generate")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), required=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--preset", type=click.Choice(sorted(PRESETS)), default="demo", show_default=True)
@click.option("--workers", type=int, default=None, help="Render processes (default: the preset's).")
@_LAYOUT
@click.option(
    "--mapping-videos/--no-mapping-videos",
    default=True,
    show_default=True,
    help="Also write every training run as mapping/<run>.mp4 (10 fps) + mapping/<run>_depth/ "
    "(16-bit PNG, mm), without poses.",
)
@click.option(
    "--test-splits/--no-test-splits",
    default=True,
    show_default=True,
    help="Also write test_set/ and test_conditions/ (read only by `egocart bench "
    "localization`; `make demo` leaves them out). With --if-stale, a store made without them "
    "gets just them added.",
)
@click.option(
    "--if-stale",
    is_flag=True,
    help="Do nothing when OUT already holds this preset, seed, layout and mapping-video choice "
    "from this generator version (and its test splits, when asked for).",
)
def generate_cmd(
    out: Path,
    seed: int,
    preset: str,
    workers: int | None,
    layout: str,
    mapping_videos: bool,
    test_splits: bool,
    if_stale: bool,
) -> None:
    """Write store.json, floor plan, zone map, EgoCart splits, test conditions, session videos
    and mapping videos."""
    man_path = out / "manifest.json"
    old = json.loads(man_path.read_text()) if if_stale and man_path.is_file() else None
    if old is not None and is_current(old, preset, seed, layout, mapping_videos, test_splits):
        click.echo(f"{out} is up to date (preset {preset}, seed {seed}, layout {layout})")
        return
    tests_only = old is not None and is_current_but_tests(old, preset, seed, layout, mapping_videos)
    if tests_only:
        click.echo(f"{out}: adding the test splits it was generated without")
    else:
        # The manifest is written last: without it a half-written store is never taken as done.
        man_path.unlink(missing_ok=True)
    t0 = time.perf_counter()
    with _bar() as progress:
        try:
            man = generate(
                out,
                seed=seed,
                preset=preset,
                workers=workers,
                progress=progress,
                layout=layout,
                mapping_videos=mapping_videos,
                test_splits=test_splits,
                tests_only=tests_only,
            )
        except ValueError as e:
            raise click.UsageError(str(e)) from e
    counts = man["counts"]
    click.echo(f"wrote {out} in {time.perf_counter() - t0:.1f} s: {counts}")


@demo_store.command(name="sessions")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), required=True)
@click.option("--seed", type=int, default=0, show_default=True, help="The demo store's seed.")
@click.option("--preset", type=click.Choice(sorted(PRESETS)), default="demo", show_default=True)
@click.option("--first", type=int, default=100, show_default=True, help="Number of the first one.")
@click.option("--count", type=int, default=8, show_default=True)
@click.option("--workers", type=int, default=None, help="Render processes (default: the preset's).")
@_LAYOUT
def sessions_cmd(
    out: Path, seed: int, preset: str, first: int, count: int, workers: int | None, layout: str
) -> None:
    """More shopper sessions (video + ground truth) beside the demo's own, for held-out checks:
    `egocart bench localization --data OUT --model M --conditions '' --sessions N` measures them."""
    t0 = time.perf_counter()
    with _bar() as progress:
        metas = generate_sessions(
            out,
            seed=seed,
            preset=preset,
            first=first,
            count=count,
            workers=workers,
            progress=progress,
            layout=layout,
        )
    click.echo(
        f"wrote {len(metas)} sessions to {out / 'sessions'} in {time.perf_counter() - t0:.1f} s"
    )


@contextmanager
def _bar() -> Iterator[Callable[[int, int], None]]:
    with Progress(
        TextColumn("[bold]rendering"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        transient=False,
    ) as bar:
        task = bar.add_task("frames", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield progress
