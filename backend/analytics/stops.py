"""Stops per zone: the cart standing still (the thesis' stop/moving behaviour) long enough.

Still runs are stored at ingest (the binned-speed rule is in `definitions.py`); a stop is a still run
of at least `min_stop_s`, attributed to the zone of its first point.
"""

from __future__ import annotations

from backend.analytics.db import STOP_SPEED_MPS, AnalyticsDB
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.schemas import StopRow, StopsResult, StoreGeometry

DEFAULT_MIN_STOP_S = 3.0


def stops(
    db: AnalyticsDB,
    filters: AnalyticsFilters,
    geometry: StoreGeometry,
    *,
    min_stop_s: float = DEFAULT_MIN_STOP_S,
) -> StopsResult:
    """Number, time and typical length of stops per zone, and the still share of zone time."""
    where, params = filters.where("start_ts")
    where_h, params_h = filters.where("hour_ts")
    sql = f"""
    WITH s AS (
        SELECT zone_id, count(*) AS n, sum(duration_s) AS total, avg(duration_s) AS mean,
            median(duration_s) AS med, count(DISTINCT session_id) AS sessions
        FROM still_runs {where} AND duration_s >= ? AND zone_id >= 0 GROUP BY zone_id
    ),
    z AS (
        SELECT zone_id, sum(seconds) AS zone_s FROM session_hours {where_h} GROUP BY zone_id
    )
    SELECT s.*, z.zone_s FROM s LEFT JOIN z USING (zone_id)
    """
    with db.cursor() as cur:
        rows = {int(r[0]): r for r in cur.execute(sql, [*params, min_stop_s, *params_h]).fetchall()}
    zmap = geometry.zone_map()
    zone_ids = [z.id for z in geometry.zones] + sorted(set(rows) - set(zmap))
    out = []
    for zid in zone_ids:
        r = rows.get(zid)
        name = zmap[zid].name if zid in zmap else f"zone {zid}"
        out.append(
            StopRow(
                zone_id=zid,
                zone_name=name,
                stops=int(r[1]) if r else 0,
                stop_s=float(r[2]) if r else 0.0,
                mean_stop_s=float(r[3]) if r else None,
                median_stop_s=float(r[4]) if r else None,
                sessions=int(r[5]) if r else 0,
                still_share=float(r[2]) / float(r[6]) if r and r[6] else 0.0,
            )
        )
    return StopsResult(
        filters=filters,
        min_stop_s=min_stop_s,
        stop_speed_mps=STOP_SPEED_MPS,
        zones=out,
        total_stops=sum(r.stops for r in out),
    )
