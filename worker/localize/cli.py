"""`egocart localize`: localize one video file offline to Parquet or CSV."""

from __future__ import annotations

from pathlib import Path

import click


def _active_model_dir(store_id: str) -> Path:
    from backend.core.settings import get_settings
    from backend.db.session import session_scope
    from backend.modelversions.service import get_active_model_version

    with session_scope(get_settings().sqlalchemy_url) as db:
        mv = get_active_model_version(db, store_id=store_id)
        if mv is None:
            raise click.ClickException(
                f"store {store_id!r} has no active localization model; run `egocart train --store {store_id} ...`"
            )
        return Path(mv.path)


@click.command("localize")
@click.argument("video", type=click.Path(path_type=Path, dir_okay=False, exists=True))
@click.option(
    "--model",
    "model_dir",
    type=click.Path(path_type=Path, file_okay=False),
    help="Model directory (default: the store's active model).",
)
@click.option("--store", "store_id", help="Store id whose active model to use.")
@click.option(
    "--out",
    "out_path",
    type=click.Path(path_type=Path, dir_okay=False),
    required=True,
    help="Output .parquet or .csv.",
)
@click.option(
    "--sample-fps", default=None, type=float, help="Sampling rate (default: settings, 3 fps)."
)
def localize(
    video: Path,
    model_dir: Path | None,
    store_id: str | None,
    out_path: Path,
    sample_fps: float | None,
) -> None:
    """Localize one video file offline."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from backend.core.settings import get_settings
    from backend.domain.spec import StoreSpec
    from backend.domain.trajectory import write_parquet_atomic
    from worker.localize.artifact import STORE
    from worker.localize.errors import LocalizationError
    from worker.localize.pipeline import localize_video_timed

    console = Console(stderr=True)
    if model_dir is None:
        if not store_id:
            raise click.UsageError("give --model DIR or --store ID")
        model_dir = _active_model_dir(store_id)
    if not (model_dir / STORE).exists():
        raise click.ClickException(f"no localization model at {model_dir}")
    store = StoreSpec.load(model_dir / STORE)
    fps = sample_fps or get_settings().sample_fps
    with Progress(
        TextColumn("{task.description:<7}"),
        BarColumn(),
        TextColumn("{task.percentage:>5.1f}%"),
        TimeElapsedColumn(),
        console=console,
    ) as bar:
        task = bar.add_task("decode", total=100.0)
        try:
            table, times = localize_video_timed(
                video,
                store=store,
                model_dir=model_dir,
                sample_fps=fps,
                progress=lambda p, s: bar.update(task, completed=p, description=s),
            )
        except LocalizationError as exc:
            raise click.ClickException(str(exc)) from exc
    if out_path.suffix.lower() == ".csv":
        import pyarrow.csv as pacsv

        out_path.parent.mkdir(parents=True, exist_ok=True)
        pacsv.write_csv(table, out_path)
    else:
        write_parquet_atomic(table, out_path)
    total = sum(times.values())
    console.print(
        f"{table.num_rows} frames -> {out_path} in {total:.2f} s ({table.num_rows / max(total, 1e-9):.0f} frames/s; "
        + ", ".join(f"{k} {v:.2f} s" for k, v in times.items())
        + ")"
    )
