"""Occupancy over time: active sessions, cart-hours and zone dwell by hour and weekday."""

from __future__ import annotations

from backend.analytics.db import AnalyticsDB
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.schemas import HourRow, OccupancyResult, StoreGeometry


def occupancy(
    db: AnalyticsDB, filters: AnalyticsFilters, geometry: StoreGeometry
) -> OccupancyResult:
    """Sessions active per hour of day and weekday (a session counts once per bucket)."""
    where, params = filters.where("hour_ts")
    local, tz_params = filters.local("hour_ts")
    sql = f"""
    WITH h AS (
        SELECT session_id, CAST(hour({local}) AS INTEGER) AS hod,
            CAST(isodow({local}) AS INTEGER) AS dow, zone_id, seconds
        FROM session_hours {where}
    )
    SELECT 'hour', hod, NULL, count(DISTINCT session_id), sum(seconds),
        sum(CASE WHEN zone_id >= 0 THEN seconds ELSE 0 END) FROM h GROUP BY hod
    UNION ALL
    SELECT 'dow', dow, NULL, count(DISTINCT session_id), sum(seconds),
        sum(CASE WHEN zone_id >= 0 THEN seconds ELSE 0 END) FROM h GROUP BY dow
    UNION ALL
    SELECT 'dow_hour', dow, hod, count(DISTINCT session_id), NULL, NULL FROM h GROUP BY dow, hod
    UNION ALL
    SELECT 'zone_hour', zone_id, hod, NULL, sum(seconds), NULL FROM h
        WHERE zone_id >= 0 GROUP BY zone_id, hod
    """
    with db.cursor() as cur:
        rows = cur.execute(sql, [*tz_params, *tz_params, *params]).fetchall()
    by_hour = {r[1]: r for r in rows if r[0] == "hour"}
    by_dow = {r[1]: r for r in rows if r[0] == "dow"}

    def hour_rows(d: dict, keys: range) -> list[HourRow]:
        return [
            HourRow(
                key=k,
                sessions=int(d[k][3]) if k in d else 0,
                cart_hours=float(d[k][4]) / 3600.0 if k in d else 0.0,
                dwell_s=float(d[k][5]) if k in d else 0.0,
            )
            for k in keys
        ]

    matrix = [[0] * 24 for _ in range(7)]
    for kind, a, b, n, _s, _d in rows:
        if kind == "dow_hour":
            matrix[int(a) - 1][int(b)] = int(n)
    known = [z.id for z in geometry.zones]
    seen = sorted({int(r[1]) for r in rows if r[0] == "zone_hour"} - set(known))
    zone_ids = known + seen
    index = {z: i for i, z in enumerate(zone_ids)}
    zone_hour = [[0.0] * 24 for _ in zone_ids]
    for kind, a, b, _n, s, _d in rows:
        if kind == "zone_hour":
            zone_hour[index[int(a)]][int(b)] = float(s)
    return OccupancyResult(
        filters=filters,
        by_hour=hour_rows(by_hour, range(24)),
        by_weekday=hour_rows(by_dow, range(1, 8)),
        weekday_hour_sessions=matrix,
        zone_ids=zone_ids,
        zone_hour_dwell_s=zone_hour,
    )
