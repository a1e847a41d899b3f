"""Zone-to-zone transitions (first order) between visits, entry and exit zones.

Visits are those of `visits.py` (pass-throughs under the threshold dropped, neighbours in the
same zone merged), so a transition never goes from a zone to itself. A transition belongs to
the time of the visit it leads into; a session's entry zone is its first visit, its exit zone
its last, each counted when that visit is inside the filters.
"""

from __future__ import annotations

from backend.analytics.db import AnalyticsDB
from backend.analytics.dwell import DEFAULT_MIN_VISIT_S
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.schemas import StoreGeometry, TransitionRow, TransitionsResult, ZoneCount
from backend.analytics.visits import visits_cte


def transitions(
    db: AnalyticsDB,
    filters: AnalyticsFilters,
    geometry: StoreGeometry,
    *,
    min_visit_s: float = DEFAULT_MIN_VISIT_S,
) -> TransitionsResult:
    """Counts and row probabilities of moves between zones, plus entry and exit zones."""
    cte, params = visits_cte(filters, min_visit_s)
    sql = (
        cte
        + """
    SELECT 'move' AS kind, prev_zone, zone_id, count(*) FROM v
        WHERE prev_zone IS NOT NULL GROUP BY prev_zone, zone_id
    UNION ALL
    SELECT 'entry', NULL, zone_id, count(*) FROM v WHERE stay_index = 1 GROUP BY zone_id
    UNION ALL
    SELECT 'exit', NULL, zone_id, count(*) FROM v WHERE is_last GROUP BY zone_id
    """
    )
    with db.cursor() as cur:
        rows = cur.execute(sql, params).fetchall()
    moves = {(int(a), int(b)): int(c) for kind, a, b, c in rows if kind == "move"}
    entries = {int(b): int(c) for kind, _a, b, c in rows if kind == "entry"}
    exits = {int(b): int(c) for kind, _a, b, c in rows if kind == "exit"}
    known = [z.id for z in geometry.zones]
    seen = {z for pair in moves for z in pair} | set(entries) | set(exits)
    zone_ids = known + sorted(seen - set(known))
    index = {z: i for i, z in enumerate(zone_ids)}
    zmap = geometry.zone_map()
    names = [zmap[z].name if z in zmap else f"zone {z}" for z in zone_ids]
    n = len(zone_ids)
    counts = [[0] * n for _ in range(n)]
    for (a, b), c in moves.items():
        counts[index[a]][index[b]] = c
    probs = [[c / s if (s := sum(row)) else 0.0 for c in row] for row in counts]
    flat = [
        TransitionRow(from_zone=a, to_zone=b, count=c, probability=probs[index[a]][index[b]])
        for (a, b), c in sorted(moves.items(), key=lambda kv: (-kv[1], kv[0]))
    ]

    def zone_counts(d: dict[int, int]) -> list[ZoneCount]:
        tot = sum(d.values())
        return [
            ZoneCount(zone_id=z, zone_name=names[index[z]], count=c, share=c / tot)
            for z, c in sorted(d.items(), key=lambda kv: (-kv[1], kv[0]))
        ]

    return TransitionsResult(
        filters=filters,
        min_visit_s=min_visit_s,
        zone_ids=zone_ids,
        zone_names=names,
        counts=counts,
        probabilities=probs,
        transitions=flat,
        entries=zone_counts(entries),
        exits=zone_counts(exits),
        sessions=sum(entries.values()),  # sessions whose first visit is in the filters
    )
