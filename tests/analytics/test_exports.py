"""Analysts download what the views show: CSV that a spreadsheet cannot turn into formulas."""

from __future__ import annotations

import csv
import io
import json
import shutil
import subprocess
from datetime import datetime
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from backend.analytics.db import AnalyticsDB
from backend.analytics.dwell import dwell
from backend.analytics.exports import (
    csv_stream,
    dataset_batches,
    escape_cell,
    parquet_stream,
)
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.schemas import StoreGeometry, ZoneInfo
from backend.analytics.synthetic import synthetic_points, write_sessions
from tests.analytics.conftest import STORE, ingest_tables, session_table, zone_centre
from tests.conftest import REPO

F = AnalyticsFilters(store_id=STORE.slug)


def read_csv(chunks: list[bytes]) -> list[list[str]]:
    return list(csv.reader(io.StringIO(b"".join(chunks).decode("utf-8"))))


GUARD_CASES = json.loads((Path(__file__).parent / "csv_guard_cases.json").read_text())


@pytest.mark.parametrize(("value", "cell"), GUARD_CASES)
def test_cells_starting_like_formulas_are_quoted_numbers_are_not(value: object, cell: str) -> None:
    assert escape_cell(value) == cell


def test_the_browser_csv_writer_guards_formulas_like_the_server() -> None:
    """frontend/src/csv.ts (the dashboard's and session list's CSVs) on the same cases."""
    node = shutil.which("node")
    ts = REPO / "frontend" / "node_modules" / "typescript"
    if node is None or not ts.is_dir():
        pytest.skip("node and the frontend's node_modules are needed")
    script = """
    const ts = require(process.argv[1]);
    const fs = require("fs");
    const src = fs.readFileSync(process.argv[2], "utf8");
    const js = ts.transpileModule(src, {compilerOptions: {module: ts.ModuleKind.CommonJS}});
    const m = {exports: {}};
    new Function("module", "exports", js.outputText)(m, m.exports);
    const cases = JSON.parse(fs.readFileSync(process.argv[3], "utf8"));
    const cells = cases.map(([v]) => m.exports.csvCell(v));
    const doc = m.exports.toCsv(["zone", "s"], [["=1+1", 2.5], ["a,b", null]]);
    process.stdout.write(JSON.stringify({cells, doc}));
    """
    out = subprocess.run(
        [
            node,
            "-e",
            script,
            str(ts),
            str(REPO / "frontend/src/csv.ts"),
            str(Path(__file__).parent / "csv_guard_cases.json"),
        ],
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    got = json.loads(out.stdout)
    for (value, cell), js in zip(GUARD_CASES, got["cells"], strict=True):
        if isinstance(value, float | int) and not isinstance(value, bool):
            assert float(js) == float(cell), value  # JavaScript writes 88331.0 as 88331
        else:
            assert js == cell == escape_cell(value), value
    assert list(csv.reader(io.StringIO(got["doc"]))) == [
        ["zone", "s"],
        ["'=1+1", "2.5"],
        ["a,b", ""],
    ]


def test_csv_numbers_are_rounded_with_units_in_the_header() -> None:
    batch = pa.RecordBatch.from_pydict(
        {
            "zone_name": ["-Aisle"],
            "total_s": [88331.00000000001],
            "share_of_time": [0.123456],
            "share_diff": [6.12e-17],
            "x": [1.23456],
            "probability": [1.0],
            "visits": [3],
        }
    )
    header, row = read_csv(list(csv_stream(iter([batch]))))
    assert header == [
        "zone_name",
        "total_s",
        "share_of_time_pct",
        "share_diff_pct",
        "x_m",
        "probability_pct",
        "visits",
    ]
    assert row == ["'-Aisle", "88331.0", "12.3", "0.0", "1.23", "100.0", "3"]


def test_dwell_csv_has_a_header_escaped_zone_names_and_the_views_numbers(
    db: AnalyticsDB, tmp_path: Path, geometry: StoreGeometry
) -> None:
    zones = [z.model_copy() for z in geometry.zones]
    zones[0] = zones[0].model_copy(update={"name": "=cmd|' /C calc'!A0"})
    geo = geometry.model_copy(update={"zones": zones})
    ingest_tables(db, [session_table("s1", [(*zone_centre(0), 60.0)])], tmp_path)
    rows = read_csv(list(csv_stream(dataset_batches(db, "dwell", F, geo))))
    header, body = rows[0], rows[1:]
    assert header[:3] == ["zone_id", "zone_name", "department"]
    first = dict(zip(header, body[0], strict=True))
    assert first["zone_name"] == "'=cmd|' /C calc'!A0"
    view = dwell(db, F, geo).zones[0]
    assert float(first["total_s"]) == pytest.approx(view.total_s, abs=0.05)
    assert int(first["visits"]) == view.visits
    assert float(first["share_of_time_pct"]) == pytest.approx(view.share_of_time * 100, abs=0.05)
    assert len(body) == len(geometry.zones)


def test_trajectories_stream_in_chunks_with_iso_timestamps(
    db: AnalyticsDB, tmp_path: Path, geometry: StoreGeometry
) -> None:
    table = synthetic_points(8, duration_s=3600, fps=3.0, seed=1, sources=("simulated",))
    db.ingest_sessions(write_sessions(table, tmp_path / "p"))
    f = F.model_copy(update={"session_ids": ["s00001", "s00004", "s00007"]})
    chunks = list(csv_stream(dataset_batches(db, "trajectories", f, geometry, batch_rows=4096)))
    assert len(chunks) >= 3 * 3 * 3600 // 4096  # streamed batch by batch, never all at once
    rows = read_csv(chunks)
    header, body = rows[0], rows[1:]
    assert len(body) == 3 * 3 * 3600
    col = {name: i for i, name in enumerate(header)}
    assert {r[col["session_id"]] for r in body} == {"s00001", "s00004", "s00007"}
    assert {r[col["source"]] for r in body} == {"simulated"}
    ts = datetime.fromisoformat(body[0][col["ts"]])
    assert ts.utcoffset() is not None and ts.utcoffset().total_seconds() == 0  # type: ignore[union-attr]
    assert body[0][col["zone_name"]].startswith("Zone ")


def test_parquet_exports_round_trip(
    db: AnalyticsDB, tmp_path: Path, geometry: StoreGeometry
) -> None:
    ingest_tables(
        db,
        [session_table("s1", [(*zone_centre(0), 30.0), (*zone_centre(5), 30.0)])],
        tmp_path,
    )
    for dataset, n_rows in (("trajectories", 180), ("visits", 2), ("transitions", 1)):
        data = b"".join(parquet_stream(dataset_batches(db, dataset, F, geometry)))  # type: ignore[arg-type]
        table = pq.read_table(pa.BufferReader(data))
        assert table.num_rows == n_rows, dataset
    grid = pq.read_table(
        pa.BufferReader(b"".join(parquet_stream(dataset_batches(db, "heatmap", F, geometry))))
    )
    assert grid.num_rows == 30 * 20 and grid.column("value_s").to_pylist().count(0.0) == 600 - 2
    tr = pq.read_table(
        pa.BufferReader(b"".join(parquet_stream(dataset_batches(db, "transitions", F, geometry))))
    ).to_pylist()
    assert tr == [
        {
            "from_zone": 0,
            "from_name": "Zone 0",
            "to_zone": 5,
            "to_name": "Zone 5",
            "count": 1,
            "probability": 1.0,
        }
    ]


def test_unknown_zone_ids_still_export(db: AnalyticsDB, tmp_path: Path) -> None:
    geo = StoreGeometry(
        store_id=STORE.slug,
        width_m=30,
        height_m=20,
        zones=[ZoneInfo(id=0, name="Only", department="d", color="#000000")],
    )
    ingest_tables(db, [session_table("s1", [(*zone_centre(5), 30.0)])], tmp_path)
    rows = read_csv(list(csv_stream(dataset_batches(db, "dwell", F, geo))))
    assert [r[0] for r in rows[1:]] == ["0", "5"] and rows[2][1] == "zone 5"


def test_zone_names_in_view_exports_are_escaped(
    db: AnalyticsDB, tmp_path: Path, geometry: StoreGeometry
) -> None:
    from datetime import date

    from backend.analytics.exports import compare_batches, occupancy_batches, stops_batches

    zones = [z.model_copy() for z in geometry.zones]
    zones[0] = zones[0].model_copy(update={"name": "@SUM(A1)"})
    geo = geometry.model_copy(update={"zones": zones})
    ingest_tables(db, [session_table("s1", [(*zone_centre(0), 60.0)])], tmp_path)
    day = date(2026, 3, 2)
    for batches in (
        occupancy_batches(db, F, geo),
        stops_batches(db, F, geo, min_stop_s=0.0),
        compare_batches(db, F, geo, a=(day, day), b=(day, day)),
    ):
        rows = read_csv(list(csv_stream(batches)))
        col = rows[0].index("zone_name")
        names = {r[col] for r in rows[1:]}
        assert "'@SUM(A1)" in names and "@SUM(A1)" not in names
