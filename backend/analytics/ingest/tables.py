"""The derived tables of a batch (`derive_tables`): one function per table, segment reductions.

The points are sorted by session and time, so runs, still runs and session hours are
contiguous: sums are `np.add.reduceat` over segment starts, and groups that are not contiguous
(cells, zones within an hour) are dense keys counted with `np.bincount`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from backend.analytics.ingest.arrays import (
    flip,
    group_dense,
    naive_ts,
    segment_starts,
    segment_stops,
    segment_sums,
)
from backend.analytics.ingest.cells import cells_table
from backend.analytics.ingest.stays import stays_table


@dataclass
class SortedBatch:
    """The columns of `derive_points`' output every table needs, and the session segments."""

    stage: pa.Table
    n: int
    t: np.ndarray
    dur: np.ndarray
    zone: np.ndarray
    ts_us: np.ndarray
    hour_us: np.ndarray
    still: np.ndarray
    zone_run: np.ndarray
    still_run: np.ndarray
    new_session: np.ndarray
    s_starts: np.ndarray
    sess_of_row: np.ndarray  # 0..n_sessions-1 for each point
    sid_col: pa.Array
    store_col: pa.Array
    source_col: pa.Array

    @classmethod
    def of(cls, stage: pa.Table) -> SortedBatch:
        n = stage.num_rows
        sid_dict = pc.dictionary_encode(stage.column("session_id")).combine_chunks()
        code = sid_dict.indices.to_numpy(zero_copy_only=False).astype(np.int64)
        new_session = np.ones(n, dtype=bool)
        new_session[1:] = code[1:] != code[:-1]
        s_starts = segment_starts(new_session)
        # Per session: its id, store and source (one each per session).
        take = pa.array(s_starts)
        return cls(
            stage=stage,
            n=n,
            t=stage.column("t").to_numpy(),
            dur=stage.column("dur_s").to_numpy(),
            zone=stage.column("zone_id").to_numpy(),
            ts_us=pc.cast(stage.column("ts"), pa.int64()).to_numpy(),
            hour_us=pc.cast(stage.column("hour_ts"), pa.int64()).to_numpy(),
            still=stage.column("still").to_numpy(zero_copy_only=False),
            zone_run=stage.column("zone_run").to_numpy(),
            still_run=stage.column("still_run").to_numpy(),
            new_session=new_session,
            s_starts=s_starts,
            sess_of_row=np.cumsum(new_session) - 1,
            sid_col=stage.column("session_id").combine_chunks().take(take),
            store_col=stage.column("store_id").combine_chunks().take(take),
            source_col=stage.column("source").combine_chunks().take(take),
        )

    def per(self, seg_sess: np.ndarray) -> tuple[pa.Array, pa.Array, pa.Array]:
        """session_id, store_id, source of segments by session number, as dictionary arrays
        over the per-session values (no string copies per row)."""
        idx = pa.array(seg_sess.astype(np.int32, copy=False))
        return tuple(  # type: ignore[return-value]
            pa.DictionaryArray.from_arrays(idx, col)
            for col in (self.sid_col, self.store_col, self.source_col)
        )


def derive_tables(stage: pa.Table) -> dict[str, pa.Table]:
    """Every derived table of a batch from `derive_points`' output (see the module doc)."""
    b = SortedBatch.of(stage)
    out: dict[str, pa.Table] = {"ingested_sessions": ingested_sessions_table(b)}
    out["zone_runs"], runs = zone_runs_table(b)
    r_sess, r_zone, r_start_t, r_end_t, r_start_us, r_dur = runs
    out["stays"] = stays_table(r_sess, r_zone, r_start_t, r_end_t, r_start_us, r_dur, b.per)
    out["still_runs"] = still_runs_table(b)
    out["session_hours"], sh_id, sh_starts = session_hours_table(b)
    out["cells"] = cells_table(b.stage, b.n, b.sess_of_row, b.hour_us, sh_id, sh_starts, b.per)
    return out


def ingested_sessions_table(b: SortedBatch) -> pa.Table:
    """One row per session: start, end, duration, number of points."""
    n, t, ts_us, s_starts = b.n, b.t, b.ts_us, b.s_starts
    counts = np.diff(np.append(s_starts, n))
    return pa.table(
        {
            "session_id": b.sid_col,
            "store_id": b.store_col,
            "source": b.source_col,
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


def zone_runs_table(b: SortedBatch) -> tuple[pa.Table, tuple[np.ndarray, ...]]:
    """Zone runs (contiguous, numbered from 1 per session), and the run columns `stays` needs."""
    n, t, dur, ts_us = b.n, b.t, b.dur, b.ts_us
    run_first = flip(b.zone_run, b.new_session)
    r_starts = segment_starts(run_first)
    r_last = segment_stops(r_starts, n) - 1
    r_sess = b.sess_of_row[r_starts]
    r_dur = np.add.reduceat(dur, r_starts) if n else dur[:0]
    r_zone = b.zone[r_starts]
    r_start_t = t[r_starts]
    r_end_t = t[r_last] + dur[r_last]
    r_start_us = np.minimum.reduceat(ts_us, r_starts) if n else ts_us[:0]
    r_npts = np.diff(np.append(r_starts, n)).astype(np.int32)
    r_sid, r_store, r_source = b.per(r_sess)
    table = pa.table(
        {
            "session_id": r_sid,
            "store_id": r_store,
            "source": r_source,
            "run_index": b.zone_run[r_starts],
            "zone_id": r_zone,
            "start_t": r_start_t,
            "end_t": r_end_t,
            "start_ts": naive_ts(r_start_us),
            "duration_s": r_dur,
            "n_points": r_npts,
        }
    )
    return table, (r_sess, r_zone, r_start_t, r_end_t, r_start_us, r_dur)


def still_runs_table(b: SortedBatch) -> pa.Table:
    """Still runs: contiguous still points, numbered per session by still_run."""
    n, still, still_run = b.n, b.still, b.still_run
    still_first = still & flip(still_run, b.new_session)
    k_starts = segment_starts(still_first)
    # Each still run stops at the next point that is not still or starts another run.
    boundary = np.flatnonzero(flip(still_run, b.new_session) | ~still)
    nxt = np.searchsorted(boundary, k_starts, side="right")
    k_stop = np.append(boundary, n)[nxt]
    k_cnt = k_stop - k_starts
    x = b.stage.column("x").to_numpy().astype(np.float64)
    y = b.stage.column("y").to_numpy().astype(np.float64)
    k_dur = segment_sums(b.dur, k_starts, k_stop)
    with np.errstate(divide="ignore", invalid="ignore"):
        k_mx = segment_sums(x, k_starts, k_stop) / k_cnt
        k_my = segment_sums(y, k_starts, k_stop) / k_cnt
    k_sid, k_store, k_source = b.per(b.sess_of_row[k_starts])
    return pa.table(
        {
            "session_id": k_sid,
            "store_id": k_store,
            "source": k_source,
            "run_index": still_run[k_starts],
            "zone_id": b.zone[k_starts],
            "start_t": b.t[k_starts],
            "start_ts": naive_ts(b.ts_us[k_starts]),
            "duration_s": k_dur,
            "x": k_mx,
            "y": k_my,
        }
    )


def session_hours_table(b: SortedBatch) -> tuple[pa.Table, np.ndarray, np.ndarray]:
    """Seconds per (session, UTC hour, zone); also each point's (session, hour) number and the
    starts of those segments, which the cells reuse."""
    n, zone, hour_us, dur = b.n, b.zone, b.hour_us, b.dur
    # Session hours: (session, hour) is contiguous; zones within it are a dense key.
    sh_first = b.new_session.copy()
    sh_first[1:] |= hour_us[1:] != hour_us[:-1]
    sh_id = np.cumsum(sh_first) - 1
    sh_starts = segment_starts(sh_first)
    zmin = int(zone.min()) if n else 0
    zspan = int(zone.max()) - zmin + 1 if n else 1
    key = sh_id * zspan + (zone.astype(np.int64) - zmin)
    uniq, grp = group_dense(key)
    g = len(uniq)
    g_sh = uniq // zspan
    table = pa.table(
        {
            **dict(
                zip(
                    ("session_id", "store_id", "source"),
                    b.per(b.sess_of_row[sh_starts[g_sh]]),
                    strict=True,
                )
            ),
            "hour_ts": naive_ts(hour_us[sh_starts[g_sh]]),
            "zone_id": (uniq % zspan + zmin).astype(np.int16),
            "seconds": np.bincount(grp, weights=dur, minlength=g),
            "still_s": np.bincount(grp, weights=np.where(b.still, dur, 0.0), minlength=g),
            "n_points": np.bincount(grp, minlength=g).astype(np.int32),
        }
    )
    return table, sh_id, sh_starts
