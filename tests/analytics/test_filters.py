"""Every view honours the same filters: dates, hours, weekdays, sources, sessions."""

from __future__ import annotations

from datetime import date, timedelta
from pathlib import Path

import pytest
from pydantic import ValidationError

from backend.analytics.db import AnalyticsDB
from backend.analytics.dwell import dwell
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.heatmap import heatmap
from backend.analytics.occupancy import occupancy
from backend.analytics.schemas import StoreGeometry
from tests.analytics.conftest import MONDAY, STORE, ingest_tables, session_table, zone_centre


@pytest.fixture
def week(db: AnalyticsDB, tmp_path: Path) -> AnalyticsDB:
    """Monday 09:00 localized in zone 0, Monday 17:00 simulated in zone 1, Sunday 09:00 in zone 2."""
    ingest_tables(
        db,
        [
            session_table("mon-am", [(*zone_centre(0), 60.0)]),
            session_table(
                "mon-pm",
                [(*zone_centre(1), 60.0)],
                start=MONDAY + timedelta(hours=8),
                source="simulated",
            ),
            session_table("sun-am", [(*zone_centre(2), 60.0)], start=MONDAY + timedelta(days=6)),
        ],
        tmp_path,
    )
    return db


def visited(db: AnalyticsDB, geometry: StoreGeometry, **kw: object) -> set[int]:
    f = AnalyticsFilters(store_id=STORE.slug, **kw)  # type: ignore[arg-type]
    return {z.zone_id for z in dwell(db, f, geometry).zones if z.visits}


def test_each_filter_selects_the_sessions_it_names(
    week: AnalyticsDB, geometry: StoreGeometry
) -> None:
    monday, sunday = MONDAY.date(), MONDAY.date() + timedelta(days=6)
    assert visited(week, geometry) == {0, 1, 2}
    assert visited(week, geometry, date_from=monday, date_to=monday) == {0, 1}
    assert visited(week, geometry, date_from=sunday) == {2}
    assert visited(week, geometry, date_to=sunday - timedelta(days=1)) == {0, 1}
    assert visited(week, geometry, hours=[9]) == {0, 2}
    assert visited(week, geometry, hours=[17, 18]) == {1}
    assert visited(week, geometry, weekdays=[7]) == {2}
    assert visited(week, geometry, weekdays=[1, 2]) == {0, 1}
    assert visited(week, geometry, sources=["simulated"]) == {1}
    assert visited(week, geometry, sources=["localized", "ground_truth"]) == {0, 2}
    assert visited(week, geometry, session_ids=["sun-am", "mon-pm"]) == {1, 2}
    assert visited(week, geometry, hours=[9], weekdays=[1]) == {0}


def test_days_and_hours_are_those_of_the_stores_time_zone(
    week: AnalyticsDB, geometry: StoreGeometry
) -> None:
    # Monday 09:00 UTC is 04:00 in New York (EST) and 10:00 in Rome (CET); Monday 17:00 UTC
    # is Monday 12:00 in New York; Sunday 09:00 UTC is 14:30 in Kolkata.
    assert visited(week, geometry, hours=[4], tz="America/New_York") == {0}
    assert visited(week, geometry, hours=[10], tz="Europe/Rome") == {0, 2}
    assert visited(week, geometry, hours=[9], tz="Europe/Rome") == set()
    assert visited(week, geometry, weekdays=[1], hours=[12], tz="America/New_York") == {1}
    sunday = MONDAY.date() + timedelta(days=6)
    assert visited(week, geometry, date_from=sunday, tz="Asia/Kolkata") == {2}
    occ = occupancy(week, AnalyticsFilters(store_id=STORE.slug, tz="America/New_York"), geometry)
    # Sunday 8 March 2026 is the first day of US summer time: 09:00 UTC is 05:00 there.
    assert [h.key for h in occ.by_hour if h.sessions] == [4, 5, 12]
    with pytest.raises(ValidationError):
        AnalyticsFilters(store_id="s", tz="Mars/Olympus")


def test_other_stores_and_hostile_values_match_nothing(
    week: AnalyticsDB, geometry: StoreGeometry
) -> None:
    f = AnalyticsFilters(store_id="x' OR '1'='1")
    assert dwell(week, f, geometry).total_s == 0
    assert visited(week, geometry, session_ids=["mon-am') OR true --"]) == set()


def test_heatmap_and_occupancy_take_the_same_filters(
    week: AnalyticsDB, geometry: StoreGeometry
) -> None:
    f = AnalyticsFilters(store_id=STORE.slug, hours=[17])
    grid = heatmap(week, f, geometry, cell_m=1.0)
    x, y = zone_centre(1)
    assert grid.values[int(y)][int(x)] == pytest.approx(60.0 - 1 / 3)
    assert grid.total == pytest.approx(60.0 - 1 / 3)
    occ = occupancy(week, AnalyticsFilters(store_id=STORE.slug, weekdays=[1]), geometry)
    assert [h.key for h in occ.by_hour if h.sessions] == [9, 17]
    assert [d.key for d in occ.by_weekday if d.sessions] == [1]


def test_invalid_filters_are_refused() -> None:
    with pytest.raises(ValidationError):
        AnalyticsFilters(store_id="s", hours=[24])
    with pytest.raises(ValidationError):
        AnalyticsFilters(store_id="s", weekdays=[0])
    with pytest.raises(ValidationError):
        AnalyticsFilters(store_id="s", sources=["imagined"])  # type: ignore[list-item]
    f = AnalyticsFilters(store_id="s", date_from=date(2026, 1, 1))
    assert f.with_dates(None, None).date_from is None
