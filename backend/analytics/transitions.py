"""Zone-to-zone transitions (first order) between stays, entry and exit zones.

Stays are those of `dwell.py` (pass-throughs under the threshold dropped, neighbours in the
same zone merged), so a transition never goes from a zone to itself.
"""

from __future__ import annotations

from backend.analytics.db import AnalyticsDB
from backend.analytics.dwell import DEFAULT_MIN_VISIT_S, stays_cte
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.schemas import StoreGeometry, TransitionRow, TransitionsResult, ZoneCount


def transitions(
    db: AnalyticsDB,
    filters: AnalyticsFilters,
    geometry: StoreGeometry,
    *,
    min_visit_s: float = DEFAULT_MIN_VISIT_S,
) -> TransitionsResult:
    """Counts and row probabilities of moves between zones, plus entry and exit zones."""
    where, params = filters.where("start_ts")
    sql = (
        stays_cte(where)
        + """,
    ordered AS (
        SELECT session_id, zone_id,
            lag(zone_id) OVER w AS prev_zone,
            row_number() OVER w AS k,
            count(*) OVER (PARTITION BY session_id) AS n
        FROM stays WINDOW w AS (PARTITION BY session_id ORDER BY stay_index)
    )
    SELECT 'move' AS kind, prev_zone, zone_id, count(*) FROM ordered
        WHERE prev_zone IS NOT NULL GROUP BY prev_zone, zone_id
    UNION ALL
    SELECT 'entry', NULL, zone_id, count(*) FROM ordered WHERE k = 1 GROUP BY zone_id
    UNION ALL
    SELECT 'exit', NULL, zone_id, count(*) FROM ordered WHERE k = n GROUP BY zone_id
    """
    )
    with db.cursor() as cur:
        rows = cur.execute(sql, [*params, min_visit_s]).fetchall()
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
        sessions=sum(entries.values()),
    )
