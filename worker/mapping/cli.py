"""`egocart map`: label a store's mapping videos by SfM, place them on the plan, accept.

egocart map --store ID [--store-json F] [--out placement.json] VIDEO...
egocart map points --placement F --piece ID --pair FRAME:X:Y --pair FRAME:X:Y
egocart map accept --placement F --out DIR [--store-json F]  # then: egocart train --data DIR
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import click


class _DefaultRun(click.Group):
    """`egocart map --store X v.mp4` means `egocart map run ...`."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and args[0] not in ("-h", "--help"):
            args = ["run", *args]
        return super().parse_args(ctx, args)


@click.group("map", cls=_DefaultRun)
def map_group() -> None:
    """Label mapping videos without poses (SfM + depth + floor plan), check, accept.

    `egocart map --store ID VIDEO...` is `egocart map run ...`; then `map points` corrects a piece
    and `map accept` writes labels for `egocart train --store ID --data DIR`.
    """


def _store(store_id: str, store_json: Path | None):  # type: ignore[no-untyped-def]
    from worker.train.cli import _load_store

    return _load_store(store_id, None, store_json)


def _summary(doc: dict[str, Any]) -> dict[str, Any]:
    pieces = doc["pieces"]
    placed = [p for p in pieces if p["status"] == "placed"]
    frames = sum(r["n_frames"] for r in doc["runs"])
    covered = sum(p["frames"][-1] - p["frames"][0] + 1 for p in placed)
    return {
        "runs": len(doc["runs"]),
        "pieces": len(pieces),
        "placed": len(placed),
        "placed_frame_frac": round(covered / max(frames, 1), 3),
        "unplaced_spans": len(doc["unplaced_spans"]),
    }


@map_group.command("run")
@click.option("--store", "store_id", required=True, help="Store id (slug).")
@click.option("--store-json", type=click.Path(path_type=Path, dir_okay=False, exists=True))
@click.option(
    "--out",
    "out_path",
    type=click.Path(path_type=Path, dir_okay=False),
    default=Path("placement.json"),
    show_default=True,
)
@click.option("--work", type=click.Path(path_type=Path, file_okay=False), help="Scratch folder.")
@click.option("--max-segment", default=150, show_default=True, help="Keyframes per SfM run.")
@click.option(
    "--threads", type=int, default=None,
    help="Cores to use: that many segments are reconstructed at once (default: all usable).",
)  # fmt: skip
@click.argument(
    "videos", nargs=-1, required=True, type=click.Path(path_type=Path, dir_okay=False, exists=True)
)
def run_cmd(
    store_id: str,
    store_json: Path | None,
    out_path: Path,
    work: Path | None,
    max_segment: int,
    threads: int | None,
    videos: tuple[Path, ...],
) -> None:
    """Map VIDEO... (each with VIDEO_STEM_depth/ beside it) and write a placement file."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from worker.mapping.pipeline import map_runs

    # no emoji codes: ":X:" in "--pair FRAME:X:Y" would print as a red cross
    console = Console(stderr=True, emoji=False)
    from worker.threads import usable_cpus

    spec = _store(store_id, store_json)
    threads = threads or usable_cpus()
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    with tempfile.TemporaryDirectory(prefix="egocart-map-") as tmp:
        wdir = work or Path(tmp)
        with Progress(
            TextColumn("{task.description:<12}"),
            BarColumn(),
            TextColumn("{task.percentage:>5.1f}%"),
            TimeElapsedColumn(),
            console=console,
        ) as bar:
            task = bar.add_task("keyframes", total=1.0)

            def progress(stage: str, frac: float) -> None:
                bar.update(task, completed=frac, description=stage)

            try:
                doc = map_runs(
                    spec, list(videos), wdir, max_segment=max_segment, threads=threads,
                    progress=progress,
                )  # fmt: skip
            except ValueError as exc:
                raise click.ClickException(str(exc)) from exc
    out_path.write_text(json.dumps(doc))
    s = _summary(doc)
    console.print(
        f"{s['pieces']} pieces, {s['placed']} placed ({100 * s['placed_frame_frac']:.0f}% of frames); "
        f"{s['unplaced_spans']} spans not placed -> {out_path}"
    )
    for r in doc["runs"]:
        if not r.get("fits_plan", True):
            console.print(
                f"  {r['run_id']}: only {100 * (r['plan_fit'] or 0):.0f} % of its path fits this "
                "store's plan: is it a video of this store? Its pieces wait for points."
            )
    for p in doc["pieces"]:
        if p["status"] != "placed":
            console.print(
                f"  {p['id']} {p['span_s'][0]:.1f}-{p['span_s'][1]:.1f} s: needs points "
                f"(`egocart map points --piece {p['id']} --pair FRAME:X:Y ...`)",
                soft_wrap=True,  # the command stays on one line, to be copied
            )
    click.echo(json.dumps({"placement": str(out_path), **s}))


@map_group.command("points")
@click.option(
    "--placement", type=click.Path(path_type=Path, dir_okay=False, exists=True), required=True
)
@click.option("--piece", "piece_id", required=True)
@click.option(
    "--pair", "pairs", multiple=True, required=True, help="FRAME:X:Y (video frame, metres)"
)
@click.option("--store-json", type=click.Path(path_type=Path, dir_okay=False, exists=True))
def points_cmd(
    placement: Path, piece_id: str, pairs: tuple[str, ...], store_json: Path | None
) -> None:
    """Place a piece from keyframe -> floor-plan point pairs (the admin's correction); with
    --store-json, score it on the plan and search again, chained from it, the later pieces of its
    run (as the store page does)."""
    from backend.domain.placement import misfit, misfit_text
    from backend.domain.planfit import PlanGrids, rechain_after, settle_points
    from worker.mapping.pipeline import load_doc, set_points

    doc = load_doc(placement)
    try:
        parsed = [(int(a), float(b), float(c)) for a, b, c in (p.split(":") for p in pairs)]
    except ValueError as exc:
        raise click.BadParameter("each --pair is FRAME:X:Y") from exc
    spec = _store(doc["store_id"], store_json) if store_json else None
    try:
        d = set_points(doc, piece_id, parsed, spec)
    except (KeyError, ValueError) as exc:
        raise click.ClickException(str(exc)) from exc
    if misfit(d):
        placement.write_text(json.dumps(doc))  # the fit is kept as the piece's candidate
        raise click.ClickException(misfit_text(d))
    again: list[str] = []
    if spec is not None:
        g = PlanGrids.for_spec(spec)
        settle_points(d, g, spec=spec)
        again = rechain_after(doc, piece_id, g)
    placement.write_text(json.dumps(doc))
    out = {"piece": piece_id, "residual_m": d["placement"]["residual_m"], "rechained": again}
    click.echo(json.dumps(out))


@map_group.command("accept")
@click.option(
    "--placement", type=click.Path(path_type=Path, dir_okay=False, exists=True), required=True
)
@click.option("--out", "out_dir", type=click.Path(path_type=Path, file_okay=False), required=True)
@click.option("--store-json", type=click.Path(path_type=Path, dir_okay=False, exists=True))
@click.option("--sample-fps", default=3.0, show_default=True)
def accept_cmd(placement: Path, out_dir: Path, store_json: Path | None, sample_fps: float) -> None:
    """Write EgoCart-format labels (DIR/train_set) for `egocart train --store ID --data DIR`."""
    from worker.mapping.labels import write_labels
    from worker.mapping.pipeline import load_doc

    try:
        doc = load_doc(placement)
    except ValueError as exc:
        raise click.ClickException(str(exc)) from exc
    spec = _store(doc["store_id"], store_json)
    out_dir.mkdir(parents=True, exist_ok=True)
    spec.dump(out_dir / "store.json")
    try:
        res = write_labels(doc, spec, out_dir, sample_fps)
    except ValueError as exc:
        raise click.ClickException(str(exc)) from exc
    if res["zones_missing"]:
        click.echo(
            f"warning: no labelled frame in zones: {', '.join(res['zones_missing'])}", err=True
        )
    click.echo(json.dumps(res))
