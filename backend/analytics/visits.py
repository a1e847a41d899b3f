"""Visits ("stays"): the unit of dwell and transitions, built from the zone runs of a session.

Runs shorter than the threshold are pass-throughs and drop out; consecutive runs left in the
same zone merge into one visit whose duration is the sum of theirs (pass-through time counts
for no zone); runs outside every zone (negative id) never count. Each visit knows the zone of
the session's previous visit (`prev_zone`, the transition into it) and whether it is the
session's last. Visits are built over the whole session, then filtered by their start time:
a visit, and the transition into it, belong to the hour it starts in.

The thresholds in `VISIT_THRESHOLDS_S` are built once at ingest (`stays` table); any other
threshold is built at query time from `zone_runs` with the same SQL.
"""

from __future__ import annotations

from backend.analytics.filters import AnalyticsFilters

VISIT_THRESHOLDS_S = (5.0, 10.0, 30.0)


def _body(kept_sql: str) -> str:
    """CTEs kept -> ordered; `kept_sql` yields zone_runs' columns plus `thr`."""
    return f"""
    kept AS ({kept_sql}),
    marked AS (
        SELECT *, CAST(coalesce(lag(zone_id) OVER w <> zone_id, true) AS INTEGER) AS new_stay
        FROM kept WINDOW w AS (PARTITION BY session_id, thr ORDER BY run_index)
    ),
    numbered AS (
        SELECT *, sum(new_stay) OVER (PARTITION BY session_id, thr ORDER BY run_index
            ROWS UNBOUNDED PRECEDING) AS stay_index
        FROM marked
    ),
    merged AS (
        SELECT session_id, thr, stay_index, any_value(store_id) AS store_id,
            any_value(source) AS source, any_value(zone_id) AS zone_id, min(start_t) AS start_t,
            max(end_t) AS end_t, min(start_ts) AS start_ts, sum(duration_s) AS duration_s,
            count(*) AS n_runs
        FROM numbered GROUP BY session_id, thr, stay_index
    ),
    ordered AS (
        SELECT *, lag(zone_id) OVER w AS prev_zone, (lead(zone_id) OVER w) IS NULL AS is_last
        FROM merged WINDOW w AS (PARTITION BY session_id, thr ORDER BY stay_index)
    )
    """


STAYS_DDL = """
CREATE TABLE IF NOT EXISTS stays (
    session_id VARCHAR NOT NULL,
    store_id VARCHAR NOT NULL,
    source VARCHAR NOT NULL,
    min_visit_s DOUBLE NOT NULL,
    stay_index INTEGER NOT NULL,
    zone_id SMALLINT NOT NULL,
    prev_zone SMALLINT,
    is_last BOOLEAN NOT NULL,
    start_t DOUBLE NOT NULL,
    end_t DOUBLE NOT NULL,
    start_ts TIMESTAMP NOT NULL,
    duration_s DOUBLE NOT NULL,
    n_runs INTEGER NOT NULL
)
"""


def visits_cte(filters: AnalyticsFilters, min_visit_s: float) -> tuple[str, list[object]]:
    """`WITH ... v AS (...)`: the visits inside the filters, one row each, and the params."""
    where, params = filters.where("start_ts")
    if any(abs(min_visit_s - t) < 1e-9 for t in VISIT_THRESHOLDS_S):
        sql = f"WITH v AS (SELECT * FROM stays {where} AND min_visit_s = ?)"
        return sql, [*params, float(min_visit_s)]
    where_s, params_s = filters.where("start_ts", time=False)
    kept = (
        "SELECT *, 0.0 AS thr FROM zone_runs " + where_s + " AND zone_id >= 0 AND duration_s >= ?"
    )
    sql = "WITH " + _body(kept) + f", v AS (SELECT * FROM ordered {where})"
    return sql, [*params_s, float(min_visit_s), *params]
