"""`egocart train`: train a store's localization model, register it and make it active."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import click
import numpy as np

from backend.core.settings import get_settings
from backend.domain.quality import model_trust
from backend.domain.spec import StoreSpec


def _load_store(store_id: str, data: Path | None, store_json: Path | None) -> StoreSpec:
    cands = [store_json] if store_json else []
    if data is not None:
        cands.append(data / "store.json")
    for c in cands:
        if c is not None and c.exists():
            return StoreSpec.load(c)
    from backend.db.session import session_scope
    from backend.stores.service import get_store_spec

    try:
        with session_scope(get_settings().sqlalchemy_url) as db:
            return get_store_spec(db, store_id)
    except Exception as exc:
        raise click.ClickException(
            f"no store.json given (--store-json or DIR/store.json) and store {store_id!r} "
            f"could not be read from the metadata DB: {exc}"
        ) from exc


def register(
    store: StoreSpec, store_id: str, model_dir: Path, metrics: dict[str, Any], version: str
) -> str:
    """Record the model version for the store in the metadata DB; make it active unless it is
    provisional and the store has a trusted one (``activation_by_trust``)."""
    from backend.db.session import session_scope
    from backend.modelversions.service import activation_by_trust, register_model_version
    from backend.stores.service import get_store, upsert_store

    settings = get_settings()
    with session_scope(settings.sqlalchemy_url) as db:
        if get_store(db, store_id) is None:
            if store.slug != store_id:
                raise click.ClickException(f"store {store_id!r} is not in the metadata DB")
            upsert_store(db, spec=store, stores_root=settings.stores_dir, source_dir=None)
        activate, why = activation_by_trust(db, store_id=store_id, metrics=metrics)
        mv = register_model_version(
            db,
            store_id=store_id,
            path=str(model_dir),
            metrics=metrics,
            version=version,
            activate=activate,
        )
        state = "is now active" if activate else "is registered, not active"
        return f"{store_id} version {mv.version} (id {mv.id}) {state}: {why}"


@click.command("train")
@click.option("--store", "store_id", required=True, help="Store id (slug), e.g. demo.")
@click.option(
    "--data",
    type=click.Path(path_type=Path, file_okay=False),
    help="EgoCart-format folder (train_set/train_set.txt).",
)
@click.option(
    "--video",
    type=click.Path(path_type=Path, dir_okay=False, exists=True),
    help="A mapping video ...",
)
@click.option(
    "--poses",
    type=click.Path(path_type=Path, dir_okay=False, exists=True),
    help="... and its poses CSV.",
)
@click.option(
    "--store-json",
    type=click.Path(path_type=Path, dir_okay=False, exists=True),
    help="store.json (default DIR/store.json, else the DB).",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(path_type=Path, file_okay=False),
    help="Model directory (default data/models/<store>/<version>).",
)
@click.option("--epochs", default=30, show_default=True, type=int)
@click.option(
    "--augment",
    "augment_copies",
    default=2,
    show_default=True,
    type=int,
    help="Augmented copies per frame.",
)
@click.option(
    "--sample-fps", default=3.0, show_default=True, type=float, help="Sampling rate of --video."
)
@click.option(
    "--max-frames", default=0, type=int, help="Use at most this many training frames (0: all)."
)
@click.option("--no-register", is_flag=True, help="Only write the model directory.")
def train(
    store_id: str,
    data: Path | None,
    video: Path | None,
    poses: Path | None,
    store_json: Path | None,
    out_dir: Path | None,
    epochs: int,
    augment_copies: int,
    sample_fps: float,
    max_frames: int,
    no_register: bool,
) -> None:
    """Train a store's localization model from mapping runs."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from worker.localize.dataset import find_split, load_egocart_split, load_video_poses
    from worker.localize.errors import LocalizationError
    from worker.localize.geometry import rasterize
    from worker.train.trainer import TrainConfig, train_store_model

    console = Console(stderr=True)
    if (data is None) == (video is None):
        raise click.UsageError("give either --data DIR or --video FILE --poses CSV")
    if video is not None and poses is None:
        raise click.UsageError("--video needs --poses")
    store = _load_store(store_id, data, store_json)
    try:
        if data is not None:
            frames = load_egocart_split(find_split(data, "train_set"), len(store.zones))
        else:
            assert video is not None and poses is not None
            grid = rasterize(store)
            frames = load_video_poses(video, poses, sample_fps, zone_of=grid.zone_at)
    except LocalizationError as exc:
        raise click.ClickException(str(exc)) from exc
    if max_frames and len(frames) > max_frames:
        frames = frames.subset(np.linspace(0, len(frames) - 1, max_frames).astype(np.int64))
    version = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    out = out_dir or get_settings().models_dir / store_id / version
    console.print(
        f"training [bold]{store_id}[/] on {len(frames)} frames ({len(set(frames.run.tolist()))} runs) -> {out}"
    )
    cfg = TrainConfig(
        epochs=epochs, augment_copies=augment_copies, cache_dir=get_settings().data_dir / "cache"
    )
    with Progress(
        TextColumn("{task.description:<9}"),
        BarColumn(),
        TextColumn("{task.percentage:>5.1f}%"),
        TimeElapsedColumn(),
        console=console,
    ) as bar:
        tasks: dict[str, Any] = {}

        def progress(stage: str, frac: float) -> None:
            if stage == "done":
                return
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=1.0)
            bar.update(tasks[stage], completed=frac)

        try:
            metrics = train_store_model(store, frames, out, cfg, progress)
        except LocalizationError as exc:
            raise click.ClickException(str(exc)) from exc
    v = metrics["val"]
    console.print(
        f"held-out blocks: PoseNet {v['posenet']['pos_mean_m']:.2f} m / {v['posenet']['ori_mean_deg']:.1f}° mean, "
        f"zones {v['posenet']['zone_acc_pct']:.1f}%; 1-NN {v['knn']['pos_mean_m']:.2f} m; "
        f"trained in {metrics['train_seconds']:.0f} s"
    )
    h, trust = metrics["held_out"], model_trust(metrics)
    if h["zone_acc"] is not None:
        console.print(
            f"held-out blocks smoothed ({h['frames']} frames): zones {100 * h['zone_acc']:.1f} %, "
            f"position {h['pos_median_m'] if h['pos_median_m'] is not None else '-'} m median; "
            + ("trusted" if trust["trusted"] else f"PROVISIONAL: {trust['reason']}")
        )
    if no_register:
        console.print(f"model written to {out} (not registered)")
    else:
        console.print(register(store, store_id, Path(out).resolve(), metrics, version))
    click.echo(
        json.dumps(
            {"model_dir": str(out), "version": version, "val": v, "trusted": trust["trusted"]}
        )
    )
