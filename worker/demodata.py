"""Write simulated shopper sessions (source 'simulated') as per-session Parquet files.

Run by `egocart demo` in a child process (backend never imports the simulator):
    python -m worker.demodata --store store.json --out DIR --n 300 --seed 7
"""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path

import click
import numpy as np
import pyarrow.compute as pc

from backend.domain.spec import StoreSpec
from backend.domain.trajectory import write_parquet_atomic


@click.command()
@click.option("--store", "store_json", type=click.Path(exists=True, path_type=Path), required=True)
@click.option("--out", type=click.Path(path_type=Path), required=True)
@click.option("--n", default=300, show_default=True)
@click.option("--seed", default=7, show_default=True)
@click.option("--days", default=7, show_default=True)
def main(store_json: Path, out: Path, n: int, seed: int, days: int) -> None:
    """Simulate n sessions over the last `days` days and write one Parquet file each."""
    from rich.progress import track

    from worker.sim.sessions import simulate_shopper_sessions

    spec = StoreSpec.load(store_json)
    today = datetime.now(UTC).replace(hour=0, minute=0, second=0, microsecond=0)
    start = today.fromordinal(today.toordinal() - days).replace(tzinfo=UTC)
    table = simulate_shopper_sessions(spec, n=n, seed=seed, start_date=start, days=days, fps=3.0)
    out.mkdir(parents=True, exist_ok=True)
    sessions = []
    ids = pc.unique(table.column("session_id")).to_pylist()
    for sid in track(ids, description="writing simulated sessions"):
        part = table.filter(pc.equal(table.column("session_id"), sid))
        x = part.column("x").to_numpy().astype(np.float64)
        y = part.column("y").to_numpy().astype(np.float64)
        t = part.column("t").to_numpy()
        file = f"{sid}.parquet"
        write_parquet_atomic(part, out / file)
        sessions.append(
            {
                "session_id": sid,
                "file": file,
                "start_ts": part.column("ts")[0].as_py().isoformat(),
                "duration_s": float(t[-1] - t[0]),
                "frames": part.num_rows,
                "distance_m": float(np.hypot(np.diff(x), np.diff(y)).sum()),
            }
        )
    (out / "manifest.json").write_text(json.dumps({"sessions": sessions}, indent=1))
    click.echo(f"wrote {len(sessions)} simulated sessions to {out}")


if __name__ == "__main__":
    main()
