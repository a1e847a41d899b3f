"""`egocart bench map-cores`: the same mapping videos mapped with the cores shared out in
different ways, in turns, in one process: ``SxT`` is S worker slots (videos mapped at once), each
job on T cores (its segments reconstructed T at once, ``worker.mapping.segments``).

``1x2`` is what `make demo`'s worker does (one slot, both cores), ``2x1`` two slots of one core,
``1x1`` one job on one core (what a map job did before it shared out its segments); ``1x2:2``
lets each segment process's OpenMP (pycolmap links libgomp) and BLAS use two threads. Every
configuration must give the same pieces; the bench says so, and prints wall seconds, the ratio
against the first configuration and the machine's load average around each.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import click


def parse_config(text: str) -> tuple[int, int, int]:
    """``"SxT"`` or ``"SxT:P"`` -> (slots, threads per job, OpenMP / BLAS threads per segment
    process, 1 unless given)."""
    body, colon, per = text.lower().partition(":")
    s, sep, t = body.partition("x")
    ok = sep and s.isdigit() and t.isdigit() and int(s) >= 1 and int(t) >= 1
    if not ok or (colon and (not per.isdigit() or int(per) < 1)):
        raise click.BadParameter(f"{text!r}: expected SLOTSxTHREADS[:PROCESS_THREADS], e.g. 1x2")
    return int(s), int(t), int(per or 1)


def pieces_key(doc: dict[str, Any]) -> str:
    """What must not depend on how the cores were shared: every piece and where it was put."""
    return json.dumps(doc["pieces"], sort_keys=True)


@click.command("map-cores")
@click.option(
    "--data", type=click.Path(path_type=Path, file_okay=False, exists=True), required=True,
    help="A generated store (its mapping/<run>.mp4 videos).",
)  # fmt: skip
@click.option("--runs", default="", help="Only these run ids (comma-separated; default all).")
@click.option(
    "--try", "configs", multiple=True, default=("1x2", "2x1", "1x1"), show_default=True,
    help="SLOTSxTHREADS[:P], in turns (P: OpenMP / BLAS threads of each segment process, "
    "default 1); the first is the baseline of the ratios.",
)  # fmt: skip
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
def bench_map_cores(data: Path, runs: str, configs: tuple[str, ...], json_out: Path | None) -> None:
    """Map the same videos with the cores shared out as S slots x T threads, in turns."""
    from backend.domain.spec import StoreSpec
    from worker.mapping.bench import map_parallel, store_videos
    from worker.mapping.segments import SEGMENT_THREADS_ENV
    from worker.threads import env_set

    spec = StoreSpec.load(data / "store.json")
    vids = store_videos(data, runs)
    plan = [(c, *parse_config(c)) for c in configs]
    rows: list[dict[str, Any]] = []
    first_key: str | None = None
    with tempfile.TemporaryDirectory(prefix="egocart-bench-cores-") as tmp:
        for name, slots, threads, per in plan:
            work = Path(tmp) / name.replace(":", "-")
            load0 = os.getloadavg()[0]
            t0 = time.perf_counter()
            with env_set({SEGMENT_THREADS_ENV: str(per)}):
                doc = map_parallel(spec, vids, work, slots, threads)
            wall = time.perf_counter() - t0
            shutil.rmtree(work, ignore_errors=True)
            key = pieces_key(doc)
            first_key = first_key or key
            frames = sum(int(r["n_frames"]) for r in doc["runs"])
            rows.append(
                {
                    "config": name,
                    "slots": slots,
                    "threads_per_job": threads,
                    "threads_per_segment_process": per,
                    "wall_s": round(wall, 1),
                    "s_per_100_frames": round(100 * wall / max(1, frames), 2),
                    "pieces": len(doc["pieces"]),
                    "same_pieces_as_first": key == first_key,
                    "load_start": round(load0, 2),
                    "load_end": round(os.getloadavg()[0], 2),
                }
            )
            r = rows[-1]
            click.echo(
                f"{name}: {r['wall_s']:.1f} s ({r['s_per_100_frames']:.2f} s / 100 frames), "
                f"x{rows[0]['wall_s'] / max(1e-9, wall):.2f} against {rows[0]['config']}, "
                f"{r['pieces']} pieces, same pieces: {r['same_pieces_as_first']}, "
                f"load {r['load_start']} -> {r['load_end']}"
            )
    out = {"data": str(data), "runs": [v.stem for v in vids], "frames": frames, "configs": rows}
    if json_out:
        json_out.write_text(json.dumps(out, indent=2))
    if not all(r["same_pieces_as_first"] for r in rows):
        raise click.ClickException("the pieces depend on how the cores were shared out")
