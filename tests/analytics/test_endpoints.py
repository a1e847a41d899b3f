"""The dashboard's requests: typed JSON, plotly figures over the floor plan, streamed exports."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from fastapi import FastAPI, HTTPException
from fastapi.testclient import TestClient

from backend.analytics.db import AnalyticsDB
from backend.analytics.endpoints import get_store_spec_for, router
from backend.analytics.schemas import StoreGeometry
from backend.domain.spec import ImageRef
from tests.analytics.conftest import MONDAY, STORE, ingest_tables, session_table, zone_centre


@pytest.fixture
def client(db: AnalyticsDB, tmp_path: Path) -> Iterator[TestClient]:
    spec = STORE.spec().model_copy(
        update={
            "floorplan": ImageRef(
                file="floorplan.png",
                width_px=600,
                height_px=400,
                pixel_to_metre=[[0.05, 0, 0], [0, -0.05, 20]],
            )
        }
    )
    geo = StoreGeometry.from_spec(spec)
    ingest_tables(
        db,
        [
            session_table("mon", [(*zone_centre(0), 60.0), (*zone_centre(5), 30.0)]),
            session_table(
                "tue",
                [(*zone_centre(0), 20.0), (*zone_centre(6), 40.0)],
                start=MONDAY + timedelta(days=1),
                source="simulated",
            ),
        ],
        tmp_path,
    )
    app = FastAPI()
    app.include_router(router)
    app.state.analytics = db

    def store(store_id: str) -> StoreGeometry:
        if store_id != STORE.slug:
            raise HTTPException(404, f"no store {store_id!r}")
        return geo

    app.dependency_overrides[get_store_spec_for] = store
    with TestClient(app) as c:
        yield c


# every source: these stories read localized and simulated sessions together
Q = {"store_id": STORE.slug, "sources": ["localized", "simulated", "ground_truth"]}


def test_real_sessions_only_unless_other_sources_are_asked_for(client: TestClient) -> None:
    """A manager's default view never adds simulated data to the real one."""
    real = client.get("/api/analytics/dwell", params={"store_id": STORE.slug}).json()
    assert real["sessions"] == 1 and real["filters"]["sources"] == ["localized"]
    both = client.get("/api/analytics/dwell", params=Q).json()
    assert both["sessions"] == 2
    r = client.get("/api/analytics/export/visits.csv", params={"store_id": STORE.slug})
    assert {x["source"] for x in csv.DictReader(io.StringIO(r.text))} == {"localized"}
    fig = client.get(
        "/api/analytics/heatmap", params={"store_id": STORE.slug, "format": "figure"}
    ).json()
    assert "simulated" not in fig["layout"]["title"]["text"]
    # a session named by id (its own page) is shown whatever its source
    one = client.get("/api/analytics/dwell", params={"store_id": STORE.slug, "session_ids": "tue"})
    assert one.json()["sessions"] == 1


def test_compare_defaults_to_the_last_seven_days_against_the_seven_before(
    client: TestClient,
) -> None:
    cmp = client.get("/api/analytics/compare", params=Q).json()
    last = MONDAY.date() + timedelta(1)  # the newest session (simulated, Tuesday)
    assert cmp["b"]["date_to"] == last.isoformat()
    assert cmp["b"]["date_from"] == (last - timedelta(6)).isoformat()
    assert cmp["a"]["date_to"] == (last - timedelta(7)).isoformat()
    assert cmp["a"]["date_from"] == (last - timedelta(13)).isoformat()
    assert (cmp["a"]["sessions"], cmp["b"]["sessions"]) == (0, 2)
    partial = client.get("/api/analytics/compare", params={**Q, "a_from": last})
    assert partial.status_code == 422 and "all four" in partial.json()["detail"]


def test_an_empty_selection_gives_figures_without_traces(client: TestClient) -> None:
    """plotly.js throws on an empty Sankey: the page shows its empty state instead."""
    for kind in ("matrix", "sankey"):
        fig = client.get(
            "/api/analytics/transitions/figure", params={**Q, "kind": kind, "hours": 3}
        ).json()
        assert fig["data"] == [], kind


def test_dwell_and_transitions_answer_as_typed_json(client: TestClient) -> None:
    r = client.get("/api/analytics/dwell", params=Q)
    assert r.status_code == 200
    zones = {z["zone_id"]: z for z in r.json()["zones"]}
    assert zones[0]["visits"] == 2 and zones[0]["total_s"] == pytest.approx(80.0)
    r = client.get("/api/analytics/dwell", params={**Q, "sources": "simulated"})
    assert {z["zone_id"] for z in r.json()["zones"] if z["visits"]} == {0, 6}
    tr = client.get("/api/analytics/transitions", params=Q).json()
    assert {(t["from_zone"], t["to_zone"]) for t in tr["transitions"]} == {(0, 5), (0, 6)}
    assert client.get("/api/analytics/dwell", params={"store_id": "nowhere"}).status_code == 404
    bad = client.get("/api/analytics/dwell", params={**Q, "hours": 25})
    assert bad.status_code == 422


def test_heatmap_grid_and_figure_over_the_floor_plan(client: TestClient) -> None:
    grid = client.get("/api/analytics/heatmap", params={**Q, "cell_m": 2}).json()
    assert (grid["nx"], grid["ny"]) == (15, 10) and grid["extent"] == [0, 30, 0, 20]
    assert sum(map(sum, grid["values"])) == pytest.approx(150.0 - 2 / 3)
    fig = client.get(
        "/api/analytics/heatmap", params={**Q, "format": "figure", "normalize": "percent"}
    ).json()
    image = fig["layout"]["images"][0]
    assert image["source"] == "/api/stores/synthetic/floorplan.png"
    assert (image["x"], image["y"], image["sizex"], image["sizey"]) == (0, 20, 30, 20)
    outlines = [t for t in fig["data"] if t["type"] == "scatter"]
    assert len(outlines) == len(STORE.spec().zones)
    assert "simulated" in fig["layout"]["title"]["text"]


def test_transition_figures_occupancy_stops_and_compare(client: TestClient) -> None:
    m = client.get("/api/analytics/transitions/figure", params=Q).json()
    assert m["data"][0]["type"] == "heatmap"
    s = client.get("/api/analytics/transitions/figure", params={**Q, "kind": "sankey"}).json()
    assert s["data"][0]["type"] == "sankey" and sum(s["data"][0]["link"]["value"]) == 2
    occ = client.get("/api/analytics/occupancy", params=Q).json()
    assert [d["sessions"] for d in occ["by_weekday"]][:2] == [1, 1]
    st = client.get("/api/analytics/stops", params=Q).json()
    assert {z["zone_id"] for z in st["zones"] if z["stops"]} == {0, 5, 6}
    day = MONDAY.date()
    cmp = client.get(
        "/api/analytics/compare",
        params={
            **Q,
            "a_from": day,
            "a_to": day,
            "b_from": day + timedelta(1),
            "b_to": day + timedelta(1),
        },
    ).json()
    z5 = next(z for z in cmp["zones"] if z["zone_id"] == 5)
    assert z5["total_s_diff"] == pytest.approx(-(30.0 - 1 / 3)) and z5["visits_diff"] == -1
    assert (cmp["a"]["sessions"], cmp["b"]["sessions"]) == (1, 1)


def test_exports_stream_csv_and_parquet(client: TestClient) -> None:
    r = client.get("/api/analytics/export/visits.csv", params=Q)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert "attachment" in r.headers["content-disposition"]
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert [(x["session_id"], x["zone_id"]) for x in rows] == [
        ("mon", "0"),
        ("mon", "5"),
        ("tue", "0"),
        ("tue", "6"),
    ]
    assert rows[2]["source"] == "simulated"
    r = client.get("/api/analytics/export/trajectories.parquet", params={**Q, "session_ids": "tue"})
    table = pq.read_table(pa.BufferReader(r.content))
    assert table.num_rows == 180 and set(table.column("session_id").to_pylist()) == {"tue"}
    assert client.get("/api/analytics/export/secrets.csv", params=Q).status_code == 422


def test_occupancy_stops_and_compare_export_what_their_views_show(client: TestClient) -> None:
    occ = client.get("/api/analytics/occupancy", params={**Q, "sources": "localized"}).json()
    r = client.get("/api/analytics/export/occupancy.csv", params={**Q, "sources": "localized"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert 'filename="synthetic-occupancy.csv"' in r.headers["content-disposition"]
    rows = list(csv.DictReader(io.StringIO(r.text)))
    hours = {int(x["hour"]): int(x["sessions"]) for x in rows if x["bucket"] == "hour"}
    assert hours == {h["key"]: h["sessions"] for h in occ["by_hour"]} and sum(hours.values()) == 1
    cells = [x for x in rows if x["bucket"] == "weekday_hour"]
    assert len(cells) == 7 * 24
    assert {(x["weekday"], x["hour"]) for x in cells if x["sessions"] != "0"} == {("1", "9")}
    zone_hours = [x for x in rows if x["bucket"] == "zone_hour" and float(x["dwell_s"])]
    assert {x["zone_name"] for x in zone_hours} == {"Zone 0", "Zone 5"}

    st = client.get("/api/analytics/stops", params={**Q, "min_stop_s": 10}).json()
    r = client.get("/api/analytics/export/stops.parquet", params={**Q, "min_stop_s": 10})
    assert r.headers["content-type"] == "application/vnd.apache.parquet"
    table = pq.read_table(pa.BufferReader(r.content)).to_pylist()
    assert [(z["zone_id"], z["stops"], z["stop_s"]) for z in table] == [
        (z["zone_id"], z["stops"], z["stop_s"]) for z in st["zones"]
    ]
    assert {z["min_stop_s"] for z in table} == {10.0}

    day = MONDAY.date()
    periods = {"a_from": day, "a_to": day, "b_from": day + timedelta(1), "b_to": day + timedelta(1)}
    r = client.get("/api/analytics/export/compare.csv", params={**Q, **periods})
    rows = {int(x["zone_id"]): x for x in csv.DictReader(io.StringIO(r.text))}
    assert float(rows[5]["total_s_diff"]) == pytest.approx(-(30.0 - 1 / 3), abs=0.05)
    assert (rows[5]["a_visits"], rows[5]["b_visits"], rows[5]["visits_diff"]) == ("1", "0", "-1")
    assert rows[5]["a_from"] == day.isoformat()
    assert client.get("/api/analytics/export/compare.csv", params=Q).status_code == 200
    assert (
        client.get("/api/analytics/export/compare.csv", params={**Q, "b_to": day}).status_code
        == 422
    )
    backwards = {**periods, "a_from": day + timedelta(3)}
    assert (
        client.get("/api/analytics/export/compare.csv", params={**Q, **backwards}).status_code
        == 422
    )
    bad = client.get("/api/analytics/export/stops.csv", params={**Q, "hours": 25})
    assert bad.status_code == 422


def test_the_schema_is_typed_for_the_generated_client(client: TestClient) -> None:
    schema = client.get("/openapi.json").json()
    dwell = schema["paths"]["/api/analytics/dwell"]["get"]
    ref = dwell["responses"]["200"]["content"]["application/json"]["schema"]["$ref"]
    assert ref.endswith("/DwellResult")
    assert "DwellRow" in schema["components"]["schemas"]
    names = {p["name"] for p in dwell["parameters"]}
    assert {"store_id", "date_from", "date_to", "hours", "weekdays", "sources"} <= names


def test_the_real_app_finds_the_store_in_the_metadata_db(settings, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Wired as the product runs: store registered through the stores service, real lifespan."""
    from backend.api.main import create_app
    from backend.db.session import session_factory
    from backend.stores.service import upsert_store
    from tests.support.auth import login_admin

    with session_factory(settings.sqlalchemy_url)() as s:
        upsert_store(s, spec=STORE.spec(), stores_root=settings.stores_dir, source_dir=None)
        s.commit()
    app = create_app(settings)
    with TestClient(app) as c:
        login_admin(c, settings)
        ingest_tables(
            app.state.analytics,
            [session_table("mon", [(*zone_centre(3), 45.0), (*zone_centre(7), 30.0)])],
            tmp_path / "p",
        )
        r = c.get("/api/analytics/dwell", params=Q)
        assert r.status_code == 200, r.text
        assert {z["zone_id"]: z["visits"] for z in r.json()["zones"] if z["visits"]} == {3: 1, 7: 1}
        assert c.get("/api/analytics/dwell", params={"store_id": "gone"}).status_code == 404


def test_large_exports_are_sized_before_they_start(client: TestClient) -> None:
    est = client.get("/api/analytics/export/trajectories/estimate", params=Q).json()
    full = client.get("/api/analytics/export/trajectories.csv", params=Q)
    assert est["rows"] == len(full.text.splitlines()) - 1
    assert est["csv_bytes"] == pytest.approx(len(full.content), rel=0.05)
    visits = client.get("/api/analytics/export/visits/estimate", params=Q).json()
    assert visits["rows"] == 4
    none = client.get("/api/analytics/export/visits/estimate", params={**Q, "hours": 3}).json()
    assert (none["rows"], none["csv_bytes"]) == (0, 0)
