"""Per-point columns added at ingest: dur_s, speed, still, zone and still runs, cells, hour."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from backend.analytics.definitions import CELL_SIZES_M, SPEED_BIN_S, STOP_SPEED_MPS
from backend.analytics.ingest.arrays import flip, per_session_index
from backend.domain.dwell import MAX_POINT_GAP_S, point_durations

HOUR_US = 3_600_000_000


def derive_points(table: pa.Table) -> pa.Table:
    """Sort by session and time; add dur_s, speed, still, run numbers, cells and hour buckets."""
    codes = pc.dictionary_encode(table.column("session_id")).combine_chunks().indices
    code = codes.to_numpy(zero_copy_only=False)
    t_raw = table.column("t").to_numpy()
    frame_raw = table.column("frame_index").to_numpy()
    # Worker files arrive one session per file in frame order: sort only when they are not.
    same = code[1:] == code[:-1]
    ordered = bool(
        np.all(code[1:] >= code[:-1])
        and np.all(
            ~same
            | (t_raw[1:] > t_raw[:-1])
            | ((t_raw[1:] == t_raw[:-1]) & (frame_raw[1:] >= frame_raw[:-1]))
        )
    )
    if not ordered:
        order = np.lexsort((frame_raw, t_raw, code))
        table = table.take(pa.array(order))
        code = code[order]
    n = len(code)
    t = table.column("t").to_numpy()
    x = table.column("x").to_numpy().astype(np.float64)
    y = table.column("y").to_numpy().astype(np.float64)
    zone = table.column("zone_id").to_numpy()

    new_session = np.ones(n, dtype=bool)
    new_session[1:] = code[1:] != code[:-1]
    starts = np.flatnonzero(new_session)
    lengths = np.diff(np.append(starts, n))
    last = np.zeros(n, dtype=bool)
    last[starts[1:] - 1] = True
    if n:
        last[-1] = True

    dur = point_durations(t, last=last, max_gap_s=MAX_POINT_GAP_S)

    zone_change = flip(zone, new_session)
    zone_run = per_session_index(zone_change, starts, lengths)

    cols: dict[str, np.ndarray] = {}
    for k, size in enumerate(CELL_SIZES_M):
        ix = np.floor(x / size).astype(np.int32)
        iy = np.floor(y / size).astype(np.int32)
        enter = flip(ix, new_session) | flip(iy, new_session)
        cols[f"ix{k}"], cols[f"iy{k}"], cols[f"enter{k}"] = ix, iy, enter.astype(np.int32)

    # Speed on time bins: mean position per bin, centred difference between neighbour bins.
    speed_bin = np.floor(t / SPEED_BIN_S).astype(np.int64)
    bin_new = flip(speed_bin, new_session)
    bin_id = np.cumsum(bin_new) - 1
    n_bins = int(bin_id[-1]) + 1 if n else 0
    counts = np.bincount(bin_id, minlength=n_bins)
    mx = np.bincount(bin_id, weights=x, minlength=n_bins) / counts
    my = np.bincount(bin_id, weights=y, minlength=n_bins) / counts
    mt = np.bincount(bin_id, weights=t, minlength=n_bins) / counts
    bin_session = code[bin_new]
    has_prev = np.zeros(n_bins, dtype=bool)
    has_prev[1:] = bin_session[1:] == bin_session[:-1]
    has_next = np.zeros(n_bins, dtype=bool)
    has_next[:-1] = bin_session[1:] == bin_session[:-1]
    ip = np.where(has_prev, np.arange(n_bins) - 1, np.arange(n_bins))
    inx = np.where(has_next, np.arange(n_bins) + 1, np.arange(n_bins))
    with np.errstate(divide="ignore", invalid="ignore"):
        dt_b = mt[inx] - mt[ip]
        bin_speed = np.hypot(mx[inx] - mx[ip], my[inx] - my[ip]) / np.where(dt_b != 0, dt_b, np.nan)
    bin_still = bin_speed < STOP_SPEED_MPS  # NaN (single-bin session) compares False
    bin_first = ~has_prev
    still_change = bin_first.copy()
    still_change[1:] |= bin_still[1:] != bin_still[:-1]
    bin_starts = np.flatnonzero(bin_first)
    bin_lengths = np.diff(np.append(bin_starts, n_bins))
    still_run_bin = per_session_index(still_change, bin_starts, bin_lengths)

    ts_us = pc.cast(table.column("ts"), pa.int64()).to_numpy()
    hour_ts = pa.array(ts_us - ts_us % HOUR_US, pa.timestamp("us"))
    speed = bin_speed[bin_id]
    extra = {
        "dur_s": pa.array(dur),
        "speed_mps": pa.array(speed, mask=np.isnan(speed)),
        "hour_ts": hour_ts,
        "still": pa.array(bin_still[bin_id]),
        "still_run": pa.array(still_run_bin[bin_id]),
        "zone_run": pa.array(zone_run),
        **{name: pa.array(v) for name, v in cols.items()},
    }
    return pa.Table.from_arrays(
        [*table.columns, *extra.values()], names=[*table.column_names, *extra]
    )
