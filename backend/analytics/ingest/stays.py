"""The `stays` table: visits per stored threshold, built from the zone runs (see `visits.py`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pyarrow as pa

from backend.analytics.ingest.arrays import naive_ts, per_session_index, segment_stops, segment_sums
from backend.analytics.visits import VISIT_THRESHOLDS_S


def stays_table(
    r_sess: np.ndarray,
    r_zone: np.ndarray,
    r_start_t: np.ndarray,
    r_end_t: np.ndarray,
    r_start_us: np.ndarray,
    r_dur: np.ndarray,
    per: Callable[[np.ndarray], tuple[pa.Array, pa.Array, pa.Array]],
) -> pa.Table:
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
        v_stops = segment_stops(v_starts, m)
        v_sess = sess[v_starts]
        v_zone = zone[v_starts]
        v = len(v_starts)
        v_first = np.ones(v, dtype=bool)
        v_first[1:] = v_sess[1:] != v_sess[:-1]
        v_last = np.ones(v, dtype=bool)
        v_last[:-1] = v_sess[1:] != v_sess[:-1]
        v_index = per_session_index(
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
                    "start_ts": naive_ts(r_start_us[keep][v_starts]),
                    "duration_s": segment_sums(r_dur[keep], v_starts, v_stops),
                    "n_runs": (v_stops - v_starts).astype(np.int32),
                }
            )
        )
    return pa.concat_tables(parts)
