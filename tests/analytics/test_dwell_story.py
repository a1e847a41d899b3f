"""A manager's questions answered on hand-written carts whose true times we know."""

from __future__ import annotations

import math
from datetime import timedelta
from pathlib import Path

import pytest

from backend.analytics.db import AnalyticsDB
from backend.analytics.dwell import dwell
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.schemas import StoreGeometry
from backend.analytics.stops import stops
from backend.analytics.transitions import transitions
from tests.analytics.conftest import MONDAY, STORE, ingest_tables, session_table, zone_centre

# Produce 60 s, a 2 s pass-through the bakery, back to produce 20 s, dairy 30 s, checkout 10 s.
LEGS = [(0, 60.0), (1, 2.0), (0, 20.0), (5, 30.0), (6, 10.0)]


def legs(zones_and_seconds: list[tuple[int, float]]) -> list[tuple[float, float, float]]:
    return [(*zone_centre(z), d) for z, d in zones_and_seconds]


@pytest.fixture
def shop(db: AnalyticsDB, tmp_path: Path) -> AnalyticsDB:
    ingest_tables(
        db,
        [
            session_table("cam3fps", legs(LEGS), fps=3.0),
            session_table("gt10fps", legs(LEGS), fps=10.0, source="ground_truth"),
            session_table("tuesday", legs([(3, 40.0)]), start=MONDAY + timedelta(days=1, hours=5)),
        ],
        tmp_path,
    )
    return db


F = AnalyticsFilters(store_id=STORE.slug)


def test_dwell_drops_pass_throughs_and_merges_the_visit_they_split(
    shop: AnalyticsDB, geometry: StoreGeometry
) -> None:
    f = F.model_copy(update={"session_ids": ["cam3fps"]})
    d = {z.zone_id: z for z in dwell(shop, f, geometry, min_visit_s=5.0).zones}
    assert d[0].visits == 1 and math.isclose(d[0].total_s, 80.0)
    assert d[1].visits == 0 and d[1].total_s == 0.0
    assert math.isclose(d[5].total_s, 30.0)
    # The last point of a session lasts 0 s, so the checkout leg is one frame short.
    assert math.isclose(d[6].total_s, 10.0 - 1 / 3)
    assert math.isclose(d[0].share_of_time, 80.0 / (120.0 - 1 / 3))
    assert d[0].reach == 1.0

    raw = {z.zone_id: z for z in dwell(shop, f, geometry, min_visit_s=0.0).zones}
    assert raw[0].visits == 2 and math.isclose(raw[0].median_visit_s or 0, 40.0)
    assert raw[1].visits == 1 and math.isclose(raw[1].total_s, 2.0)


def test_time_comes_from_timestamps_not_from_counting_frames(
    shop: AnalyticsDB, geometry: StoreGeometry
) -> None:
    by_source = {}
    for source in ("localized", "ground_truth"):
        f = F.model_copy(update={"sources": [source], "date_to": MONDAY.date()})
        by_source[source] = {z.zone_id: z.total_s for z in dwell(shop, f, geometry).zones}
    for zid in (0, 5):
        assert math.isclose(by_source["localized"][zid], by_source["ground_truth"][zid])


def test_reach_is_the_share_of_sessions_that_visited(
    shop: AnalyticsDB, geometry: StoreGeometry
) -> None:
    d = dwell(shop, F, geometry)
    rows = {z.zone_id: z for z in d.zones}
    assert d.sessions == 3
    assert rows[0].sessions == 2 and math.isclose(rows[0].reach, 2 / 3)
    assert rows[3].sessions == 1 and math.isclose(rows[3].total_s, 40.0 - 1 / 3)


def test_transitions_follow_the_route_without_self_loops(
    shop: AnalyticsDB, geometry: StoreGeometry
) -> None:
    f = F.model_copy(update={"session_ids": ["cam3fps", "gt10fps"]})
    tr = transitions(shop, f, geometry, min_visit_s=5.0)
    assert {(t.from_zone, t.to_zone): t.count for t in tr.transitions} == {(0, 5): 2, (5, 6): 2}
    assert tr.probabilities[0][5] == 1.0
    assert [(e.zone_id, e.count) for e in tr.entries] == [(0, 2)]
    assert [(e.zone_id, e.count) for e in tr.exits] == [(6, 2)]
    raw = transitions(shop, f, geometry, min_visit_s=0.0)
    got = {(t.from_zone, t.to_zone): t.count for t in raw.transitions}
    assert got == {(0, 1): 2, (1, 0): 2, (0, 5): 2, (5, 6): 2}
    assert math.isclose(raw.probabilities[0][1], 0.5)


def test_a_cart_standing_in_a_zone_makes_a_stop_there(
    shop: AnalyticsDB, geometry: StoreGeometry
) -> None:
    f = F.model_copy(update={"session_ids": ["cam3fps"]})
    s = {z.zone_id: z for z in stops(shop, f, geometry, min_stop_s=3.0).zones}
    assert s[0].stops == 2 and s[5].stops == 1 and s[6].stops == 1
    assert s[1].stops == 0
    # Speed is measured on 2 s bins from the neighbour bins, so the bin on each side of a jump
    # between legs moves: produce keeps 58 + 16 s of its 60 + 20, dairy 26 of 30, and the
    # checkout 7.67 of its 9.67 s (only its first bin touches a jump).
    assert s[0].stop_s == pytest.approx(58.0 + 16.0)
    assert s[5].stop_s == pytest.approx(26.0)
    assert s[6].stop_s == pytest.approx(8.0 - 1 / 3)
    assert s[5].still_share == pytest.approx(26.0 / (30.0 - 0.0))


def test_comparing_two_days_lists_zones_seen_in_either(
    shop: AnalyticsDB, geometry: StoreGeometry
) -> None:
    from backend.analytics.compare import compare

    small = geometry.model_copy(update={"zones": [z for z in geometry.zones if z.id != 3]})
    monday = MONDAY.date()
    tuesday = monday + timedelta(days=1)
    cmp = compare(shop, F, small, a=(monday, monday), b=(tuesday, tuesday))
    rows = {r.zone_id: r for r in cmp.zones}
    # Zone 3 is missing from the store spec (deleted since) but Tuesday's cart stood there.
    assert rows[3].a.visits == 0 and rows[3].b.visits == 1
    assert rows[3].total_s_diff == pytest.approx(40.0 - 1 / 3)
    assert rows[0].visits_diff == -2 and rows[0].a.total_s == pytest.approx(160.0)
    assert (cmp.a.sessions, cmp.b.sessions) == (2, 1)
    assert cmp.a.transitions == 4 and cmp.b.transitions == 0
