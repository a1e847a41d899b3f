"""Per-point columns computed once at ingest, vectorized over a batch of sessions (numpy on Arrow).

DuckDB window passes over the points cost about 2 CPU-seconds per million points (measured
on the 2-core dev machine), half the ingest goal; the same sequential logic in numpy over
sorted arrays costs a tenth of that. The derived tables (`derive_tables`) are segment
reductions over the same sorted arrays, inserted into DuckDB as Arrow tables; the definitions
are those in `definitions.py` and `visits.py`.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from backend.analytics.definitions import CELL_SIZES_M, MAX_POINT_GAP_S, SPEED_BIN_S, STOP_SPEED_MPS
from backend.analytics.visits import VISIT_THRESHOLDS_S
from backend.domain.dwell import point_durations

HOUR_US = 3_600_000_000
# `cells.seen_before` / `entered_before` hold one bit per earlier hour up to this far back; a
# heatmap over sessions that span more hours counts distinct sessions instead (`heatmap.py`).
MAX_EARLIER_HOURS = 62


def _per_session_index(change: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """1-based running count of `change` flags, restarting at each session."""
    cs = np.cumsum(change, dtype=np.int64)
    base = np.repeat(cs[starts] - 1, lengths)
    return (cs - base).astype(np.int32)


def _flip(values: np.ndarray, new_session: np.ndarray) -> np.ndarray:
    """True where a value differs from the previous one or a session starts."""
    out = new_session.copy()
    out[1:] |= values[1:] != values[:-1]
    return out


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

    zone_change = _flip(zone, new_session)
    zone_run = _per_session_index(zone_change, starts, lengths)

    cols: dict[str, np.ndarray] = {}
    for k, size in enumerate(CELL_SIZES_M):
        ix = np.floor(x / size).astype(np.int32)
        iy = np.floor(y / size).astype(np.int32)
        enter = _flip(ix, new_session) | _flip(iy, new_session)
        cols[f"ix{k}"], cols[f"iy{k}"], cols[f"enter{k}"] = ix, iy, enter.astype(np.int32)

    # Speed on time bins: mean position per bin, centred difference between neighbour bins.
    speed_bin = np.floor(t / SPEED_BIN_S).astype(np.int64)
    bin_new = _flip(speed_bin, new_session)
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
    still_run_bin = _per_session_index(still_change, bin_starts, bin_lengths)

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


def _segments(flags: np.ndarray) -> np.ndarray:
    """Start index of each segment (flags mark a segment's first row)."""
    return np.flatnonzero(flags)


def _group_dense(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct keys in ascending order and each row's group number (bincount when dense)."""
    n = len(key)
    if n == 0:
        return key[:0], np.zeros(0, dtype=np.int64)
    top = int(key.max()) + 1
    if top <= 4 * n + (1 << 20):
        present = np.bincount(key, minlength=top) > 0
        uniq = np.flatnonzero(present)
        rank = np.cumsum(present) - 1
        return uniq, rank[key]
    uniq, inverse = np.unique(key, return_inverse=True)
    return uniq, inverse.ravel()


def _naive_ts(us: np.ndarray) -> pa.Array:
    return pa.array(us, pa.timestamp("us"))


def derive_tables(stage: pa.Table) -> dict[str, pa.Table]:
    """Every derived table of a batch from `derive_points`' output, by segment reductions.

    The points are sorted by session and time, so runs, still runs and session hours are
    contiguous: sums are `np.add.reduceat` over segment starts and groups that are not
    contiguous (cells, zones within an hour) are dense keys counted with `np.bincount`.
    """
    n = stage.num_rows
    sid_dict = pc.dictionary_encode(stage.column("session_id")).combine_chunks()
    code = sid_dict.indices.to_numpy(zero_copy_only=False).astype(np.int64)
    t = stage.column("t").to_numpy()
    dur = stage.column("dur_s").to_numpy()
    zone = stage.column("zone_id").to_numpy()
    ts_us = pc.cast(stage.column("ts"), pa.int64()).to_numpy()
    hour_us = pc.cast(stage.column("hour_ts"), pa.int64()).to_numpy()
    still = stage.column("still").to_numpy(zero_copy_only=False)
    zone_run = stage.column("zone_run").to_numpy()
    still_run = stage.column("still_run").to_numpy()

    new_session = np.ones(n, dtype=bool)
    new_session[1:] = code[1:] != code[:-1]
    s_starts = _segments(new_session)
    s_ends = np.append(s_starts[1:], n)
    sess_code = code[s_starts]
    # Per session: its id, store and source (one each per session).
    sid_col = stage.column("session_id").combine_chunks().take(pa.array(s_starts))
    store_col = stage.column("store_id").combine_chunks().take(pa.array(s_starts))
    source_col = stage.column("source").combine_chunks().take(pa.array(s_starts))
    sess_of_row = np.cumsum(new_session) - 1  # 0..n_sessions-1 for each point

    def per(seg_sess: np.ndarray) -> tuple[pa.Array, pa.Array, pa.Array]:
        # Dictionary arrays over the per-session values: no string copies per row.
        idx = pa.array(seg_sess.astype(np.int32, copy=False))
        return tuple(  # type: ignore[return-value]
            pa.DictionaryArray.from_arrays(idx, col) for col in (sid_col, store_col, source_col)
        )

    out: dict[str, pa.Table] = {}
    counts = np.diff(np.append(s_starts, n))
    out["ingested_sessions"] = pa.table(
        {
            "session_id": sid_col,
            "store_id": store_col,
            "source": source_col,
            "start_ts": pa.array(
                np.minimum.reduceat(ts_us, s_starts) if n else ts_us[:0],
                pa.timestamp("us", tz="UTC"),
            ),
            "end_ts": pa.array(
                np.maximum.reduceat(ts_us, s_starts) if n else ts_us[:0],
                pa.timestamp("us", tz="UTC"),
            ),
            "duration_s": (np.maximum.reduceat(t, s_starts) - np.minimum.reduceat(t, s_starts))
            if n
            else t[:0],
            "n_points": counts.astype(np.int32),
        }
    )
    del s_ends, sess_code

    # Zone runs: contiguous, numbered from 1 per session.
    run_first = _flip(zone_run, new_session)
    r_starts = _segments(run_first)
    r_last = _stops(r_starts, n) - 1
    r_sess = sess_of_row[r_starts]
    r_dur = np.add.reduceat(dur, r_starts) if n else dur[:0]
    r_zone = zone[r_starts]
    r_start_t = t[r_starts]
    r_end_t = t[r_last] + dur[r_last]
    r_start_us = np.minimum.reduceat(ts_us, r_starts) if n else ts_us[:0]
    r_npts = np.diff(np.append(r_starts, n)).astype(np.int32)
    r_sid, r_store, r_source = per(r_sess)
    out["zone_runs"] = pa.table(
        {
            "session_id": r_sid,
            "store_id": r_store,
            "source": r_source,
            "run_index": zone_run[r_starts],
            "zone_id": r_zone,
            "start_t": r_start_t,
            "end_t": r_end_t,
            "start_ts": _naive_ts(r_start_us),
            "duration_s": r_dur,
            "n_points": r_npts,
        }
    )
    out["stays"] = _stays(r_sess, r_zone, r_start_t, r_end_t, r_start_us, r_dur, per)

    # Still runs: contiguous still points, numbered per session by still_run.
    still_first = still & _flip(still_run, new_session)
    k_starts = _segments(still_first)
    # Each still run stops at the next point that is not still or starts another run.
    boundary = np.flatnonzero(_flip(still_run, new_session) | ~still)
    nxt = np.searchsorted(boundary, k_starts, side="right")
    k_stop = np.append(boundary, n)[nxt]
    k_cnt = k_stop - k_starts
    x = stage.column("x").to_numpy().astype(np.float64)
    y = stage.column("y").to_numpy().astype(np.float64)
    k_dur = _segment_sums(dur, k_starts, k_stop)
    with np.errstate(divide="ignore", invalid="ignore"):
        k_mx = _segment_sums(x, k_starts, k_stop) / k_cnt
        k_my = _segment_sums(y, k_starts, k_stop) / k_cnt
    k_sid, k_store, k_source = per(sess_of_row[k_starts])
    out["still_runs"] = pa.table(
        {
            "session_id": k_sid,
            "store_id": k_store,
            "source": k_source,
            "run_index": still_run[k_starts],
            "zone_id": zone[k_starts],
            "start_t": t[k_starts],
            "start_ts": _naive_ts(ts_us[k_starts]),
            "duration_s": k_dur,
            "x": k_mx,
            "y": k_my,
        }
    )

    # Session hours: (session, hour) is contiguous; zones within it are a dense key.
    sh_first = new_session.copy()
    sh_first[1:] |= hour_us[1:] != hour_us[:-1]
    sh_id = np.cumsum(sh_first) - 1
    sh_starts = _segments(sh_first)
    zmin = int(zone.min()) if n else 0
    zspan = int(zone.max()) - zmin + 1 if n else 1
    key = sh_id * zspan + (zone.astype(np.int64) - zmin)
    uniq, grp = _group_dense(key)
    g = len(uniq)
    g_sh = uniq // zspan
    out["session_hours"] = pa.table(
        {
            **dict(
                zip(
                    ("session_id", "store_id", "source"),
                    per(sess_of_row[sh_starts[g_sh]]),
                    strict=True,
                )
            ),
            "hour_ts": _naive_ts(hour_us[sh_starts[g_sh]]),
            "zone_id": (uniq % zspan + zmin).astype(np.int16),
            "seconds": np.bincount(grp, weights=dur, minlength=g),
            "still_s": np.bincount(grp, weights=np.where(still, dur, 0.0), minlength=g),
            "n_points": np.bincount(grp, minlength=g).astype(np.int32),
        }
    )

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
        uniq, grp = _group_dense(sh_id * (w * h) + cell)
        g = len(uniq)
        g_sh = uniq // (w * h)
        g_cell = uniq % (w * h)
        entries = np.bincount(grp, weights=enter, minlength=g).astype(np.int64)
        # Earlier hours of the session in (or with entries into) the cell: groups are in
        # (session, hour) order, so a stable sort by (session, cell) keeps hours ascending.
        g_sess = sess_of_row[sh_starts[g_sh]]
        order = np.argsort(g_sess * (w * h) + g_cell, kind="stable")
        sk = (g_sess * (w * h) + g_cell)[order]
        seen_before, entered_before = _earlier_hours(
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
                    "hour_ts": _naive_ts(hour_us[sh_starts[g_sh]]),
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
    out["cells"] = pa.concat_tables(parts)
    return out


def _earlier_hours(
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


def _stops(starts: np.ndarray, n: int) -> np.ndarray:
    """End (exclusive) of each segment given the starts of segments covering [0, n)."""
    return np.append(starts[1:], n) if len(starts) else starts.copy()


def _segment_sums(v: np.ndarray, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """Sum of v[start:stop] for each (start, stop), start < stop, starts ascending."""
    if len(starts) == 0:
        return np.zeros(0)
    idx = np.empty(2 * len(starts), dtype=np.int64)
    idx[0::2], idx[1::2] = starts, stops
    return np.add.reduceat(np.append(v, 0.0), idx)[0::2]


def _stays(r_sess, r_zone, r_start_t, r_end_t, r_start_us, r_dur, per) -> pa.Table:  # type: ignore[no-untyped-def]
    """Visits for every stored threshold from the zone runs (see `visits.py`)."""
    parts = []
    for thr in VISIT_THRESHOLDS_S:
        keep = np.flatnonzero((r_zone >= 0) & (r_dur >= thr))
        sess, zone = r_sess[keep], r_zone[keep]
        m = len(keep)
        first_in_session = np.ones(m, dtype=bool)
        first_in_session[1:] = sess[1:] != sess[:-1]
        new_stay = first_in_session.copy()
        new_stay[1:] |= zone[1:] != zone[:-1]
        v_starts = np.flatnonzero(new_stay)
        v_stops = _stops(v_starts, m)
        v_sess = sess[v_starts]
        v_zone = zone[v_starts]
        v = len(v_starts)
        v_first = np.ones(v, dtype=bool)
        v_first[1:] = v_sess[1:] != v_sess[:-1]
        v_last = np.ones(v, dtype=bool)
        v_last[:-1] = v_sess[1:] != v_sess[:-1]
        v_index = _per_session_index(
            v_first | True, np.flatnonzero(v_first), np.diff(np.append(np.flatnonzero(v_first), v))
        )
        prev = np.empty(v, dtype=np.int16)
        prev[1:] = v_zone[:-1]
        prev[v_first] = 0
        sid, store, source = per(v_sess)
        parts.append(
            pa.table(
                {
                    "session_id": sid,
                    "store_id": store,
                    "source": source,
                    "min_visit_s": np.full(v, thr),
                    "stay_index": v_index,
                    "zone_id": v_zone,
                    "prev_zone": pa.array(prev, mask=v_first),
                    "is_last": v_last,
                    "start_t": r_start_t[keep][v_starts],
                    "end_t": r_end_t[keep][v_stops - 1],
                    "start_ts": _naive_ts(r_start_us[keep][v_starts]),
                    "duration_s": _segment_sums(r_dur[keep], v_starts, v_stops),
                    "n_runs": (v_stops - v_starts).astype(np.int32),
                }
            )
        )
    return pa.concat_tables(parts)
