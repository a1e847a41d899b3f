"""Period comparison: dwell per zone and headline figures for two date ranges, with differences."""

from __future__ import annotations

from datetime import date

from backend.analytics.db import AnalyticsDB
from backend.analytics.dwell import DEFAULT_MIN_VISIT_S, dwell
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.schemas import (
    CompareResult,
    CompareRow,
    DwellRow,
    PeriodSummary,
    StoreGeometry,
)
from backend.analytics.transitions import transitions


def _summary(
    db: AnalyticsDB, f: AnalyticsFilters, geometry: StoreGeometry, min_visit_s: float
) -> tuple[PeriodSummary, dict[int, DwellRow]]:
    d = dwell(db, f, geometry, min_visit_s=min_visit_s)
    tr = transitions(db, f, geometry, min_visit_s=min_visit_s)
    where, params = f.where("hour_ts")
    with db.cursor() as cur:
        row = cur.execute(f"SELECT sum(seconds) FROM session_hours {where}", params).fetchone()
    cart_s = float(row[0]) if row and row[0] is not None else 0.0
    summary = PeriodSummary(
        date_from=f.date_from.isoformat() if f.date_from else None,
        date_to=f.date_to.isoformat() if f.date_to else None,
        sessions=d.sessions,
        total_s=d.total_s,
        mean_session_s=cart_s / d.sessions if d.sessions else None,
        transitions=sum(t.count for t in tr.transitions),
    )
    return summary, {r.zone_id: r for r in d.zones}


def _empty(like: DwellRow) -> DwellRow:
    """The row of a zone nobody visited in a period (it appears only in the other one)."""
    return like.model_copy(
        update={
            "total_s": 0.0,
            "share_of_time": 0.0,
            "visits": 0,
            "mean_visit_s": None,
            "median_visit_s": None,
            "sessions": 0,
            "reach": 0.0,
        }
    )


def compare(
    db: AnalyticsDB,
    filters: AnalyticsFilters,
    geometry: StoreGeometry,
    *,
    a: tuple[date | None, date | None],
    b: tuple[date | None, date | None],
    min_visit_s: float = DEFAULT_MIN_VISIT_S,
) -> CompareResult:
    """Period B minus period A for every zone (the other filters apply to both)."""
    sa, za = _summary(db, filters.with_dates(*a), geometry, min_visit_s)
    sb, zb = _summary(db, filters.with_dates(*b), geometry, min_visit_s)
    rows = []
    for zid in [*za, *(z for z in zb if z not in za)]:
        ra = za.get(zid) or _empty(zb[zid])
        rb = zb.get(zid) or _empty(ra)
        med = (
            rb.median_visit_s - ra.median_visit_s
            if ra.median_visit_s is not None and rb.median_visit_s is not None
            else None
        )
        rows.append(
            CompareRow(
                zone_id=zid,
                zone_name=ra.zone_name,
                a=ra,
                b=rb,
                total_s_diff=rb.total_s - ra.total_s,
                share_diff=rb.share_of_time - ra.share_of_time,
                visits_diff=rb.visits - ra.visits,
                reach_diff=rb.reach - ra.reach,
                median_visit_s_diff=med,
            )
        )
    return CompareResult(filters=filters, min_visit_s=min_visit_s, a=sa, b=sb, zones=rows)
