"""Dwell per zone: total time, share, visits, mean/median visit, reach (visits: `visits.py`)."""

from __future__ import annotations

from backend.analytics.db import AnalyticsDB
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.schemas import DwellResult, DwellRow, StoreGeometry
from backend.analytics.visits import visits_cte

DEFAULT_MIN_VISIT_S = 5.0


def active_sessions(db: AnalyticsDB, filters: AnalyticsFilters) -> int:
    """Sessions with any time inside the filter (the denominator of reach)."""
    where, params = filters.where("hour_ts")
    with db.cursor() as cur:
        row = cur.execute(
            f"SELECT count(DISTINCT session_id) FROM session_hours {where}", params
        ).fetchone()
    return int(row[0]) if row else 0


def dwell(
    db: AnalyticsDB,
    filters: AnalyticsFilters,
    geometry: StoreGeometry,
    *,
    min_visit_s: float = DEFAULT_MIN_VISIT_S,
) -> DwellResult:
    """Dwell per zone of the store, every zone listed (zeros where nobody stayed)."""
    cte, params = visits_cte(filters, min_visit_s)
    sql = (
        cte
        + """
    SELECT zone_id, sum(duration_s), count(*), avg(duration_s), median(duration_s),
        count(DISTINCT session_id)
    FROM v GROUP BY zone_id
    """
    )
    with db.cursor() as cur:
        rows = {int(r[0]): r for r in cur.execute(sql, params).fetchall()}
    n_sessions = active_sessions(db, filters)
    total = float(sum(r[1] for r in rows.values()))
    zone_ids = [z.id for z in geometry.zones] + sorted(set(rows) - {z.id for z in geometry.zones})
    zmap = geometry.zone_map()
    out = []
    for zid in zone_ids:
        z = zmap.get(zid)
        r = rows.get(zid)
        t = float(r[1]) if r else 0.0
        out.append(
            DwellRow(
                zone_id=zid,
                zone_name=z.name if z else f"zone {zid}",
                department=z.department if z else "unknown",
                color=z.color if z else "#999999",
                total_s=t,
                share_of_time=t / total if total > 0 else 0.0,
                visits=int(r[2]) if r else 0,
                mean_visit_s=float(r[3]) if r else None,
                median_visit_s=float(r[4]) if r else None,
                sessions=int(r[5]) if r else 0,
                reach=(int(r[5]) / n_sessions) if r and n_sessions else 0.0,
            )
        )
    return DwellResult(
        filters=filters, min_visit_s=min_visit_s, sessions=n_sessions, total_s=total, zones=out
    )
