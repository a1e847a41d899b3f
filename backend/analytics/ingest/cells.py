"""The `cells` table: seconds, points and entries per heatmap cell, session and UTC hour."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pyarrow as pa

from backend.analytics.definitions import CELL_SIZES_M
from backend.analytics.ingest.arrays import group_dense, naive_ts
from backend.analytics.ingest.points import HOUR_US

# `cells.seen_before` / `entered_before` hold one bit per earlier hour up to this far back; a
# heatmap over sessions that span more hours counts distinct sessions instead (`heatmap.py`).
MAX_EARLIER_HOURS = 62


def cells_table(
    stage: pa.Table,
    n: int,
    sess_of_row: np.ndarray,
    hour_us: np.ndarray,
    sh_id: np.ndarray,
    sh_starts: np.ndarray,
    per: Callable[[np.ndarray], tuple[pa.Array, pa.Array, pa.Array]],
) -> pa.Table:
    """Cells of every size in `CELL_SIZES_M`; ``sh_id`` / ``sh_starts`` number the points'
    (session, hour) segments (`session_hours_table`)."""
    dur = stage.column("dur_s").to_numpy()
    # Cells per size: (session, hour) contiguous, (ix, iy) a dense key within it.
    parts = []
    for k, size in enumerate(CELL_SIZES_M):
        ix = stage.column(f"ix{k}").to_numpy().astype(np.int64)
        iy = stage.column(f"iy{k}").to_numpy().astype(np.int64)
        enter = stage.column(f"enter{k}").to_numpy()
        x0, y0 = (int(ix.min()), int(iy.min())) if n else (0, 0)
        w = int(ix.max()) - x0 + 1 if n else 1
        h = int(iy.max()) - y0 + 1 if n else 1
        cell = (ix - x0) * h + (iy - y0)
        uniq, grp = group_dense(sh_id * (w * h) + cell)
        g = len(uniq)
        g_sh = uniq // (w * h)
        g_cell = uniq % (w * h)
        entries = np.bincount(grp, weights=enter, minlength=g).astype(np.int64)
        # Earlier hours of the session in (or with entries into) the cell: groups are in
        # (session, hour) order, so a stable sort by (session, cell) keeps hours ascending.
        g_sess = sess_of_row[sh_starts[g_sh]]
        order = np.argsort(g_sess * (w * h) + g_cell, kind="stable")
        sk = (g_sess * (w * h) + g_cell)[order]
        seen_before, entered_before = earlier_hours(
            sk, (hour_us[sh_starts[g_sh]] // HOUR_US)[order], entries[order] > 0
        )
        seen_mask = np.empty(g, dtype=np.int64)
        seen_mask[order] = seen_before
        entered_mask = np.empty(g, dtype=np.int64)
        entered_mask[order] = entered_before
        parts.append(
            pa.table(
                {
                    **dict(zip(("session_id", "store_id", "source"), per(g_sess), strict=True)),
                    "hour_ts": naive_ts(hour_us[sh_starts[g_sh]]),
                    "cell_m": pa.array(np.full(g, size, dtype=np.float32)),
                    "ix": (g_cell // h + x0).astype(np.int32),
                    "iy": (g_cell % h + y0).astype(np.int32),
                    "seconds": np.bincount(grp, weights=dur, minlength=g),
                    "n_points": np.bincount(grp, minlength=g).astype(np.int32),
                    "entries": entries.astype(np.int32),
                    "seen_before": seen_mask,
                    "entered_before": entered_mask,
                }
            )
        )
    return pa.concat_tables(parts)


def earlier_hours(
    key: np.ndarray, hour: np.ndarray, entered: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per row of (key, hour) sorted rows: bit d set if the same key has a row d hours earlier
    (resp. one with entries), for d in 1..`MAX_EARLIER_HOURS`; hours are distinct per key."""
    n = len(key)
    seen = np.zeros(n, dtype=np.int64)
    entered_before = np.zeros(n, dtype=np.int64)
    for lag in range(1, n):
        d = hour[lag:] - hour[:-lag]
        same = (key[lag:] == key[:-lag]) & (d <= MAX_EARLIER_HOURS)
        # Hours grow within a key, so once no pair at this lag is in range none further is.
        if not same.any():
            break
        bit = np.left_shift(np.int64(1), np.where(same, d, 0))
        seen[lag:] |= np.where(same, bit, 0)
        entered_before[lag:] |= np.where(same & entered[:-lag], bit, 0)
    return seen, entered_before
