"""Exports for analysts: trajectories, visits, dwell, transitions, the heatmap grid, occupancy,
stops and the period comparison.

Every dataset is produced as Arrow record batches with the views' filters, then written as CSV
(streamed, UTF-8, header row, ISO 8601 timestamps, spreadsheet formulas escaped) or Parquet.
"""

from __future__ import annotations

import csv
import io
import math
import tempfile
from collections.abc import Callable, Iterator
from datetime import date, datetime
from typing import Any, Literal

import pyarrow as pa
import pyarrow.parquet as pq

from backend.analytics.compare import compare
from backend.analytics.db import AnalyticsDB
from backend.analytics.dwell import DEFAULT_MIN_VISIT_S, dwell
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.heatmap import Metric, Normalize, heatmap
from backend.analytics.occupancy import occupancy
from backend.analytics.schemas import StoreGeometry
from backend.analytics.stops import DEFAULT_MIN_STOP_S, stops
from backend.analytics.transitions import transitions
from backend.analytics.visits import visits_cte

Dataset = Literal["trajectories", "visits", "dwell", "transitions", "heatmap"]
DATASETS: tuple[str, ...] = ("trajectories", "visits", "dwell", "transitions", "heatmap")
BATCH_ROWS = 65_536
# A spreadsheet runs a cell starting with one of these as a formula (CSV injection).
FORMULA_PREFIXES = ("=", "+", "-", "@", "\t", "\r")


def _zones_table(geometry: StoreGeometry) -> pa.Table:
    return pa.table(
        {
            "zone_id": pa.array([z.id for z in geometry.zones], pa.int16()),
            "zone_name": [z.name for z in geometry.zones],
            "department": [z.department for z in geometry.zones],
        }
    )


def _query_batches(
    db: AnalyticsDB, sql: str, params: list[object], geometry: StoreGeometry, batch_rows: int
) -> Iterator[pa.RecordBatch]:
    with db.cursor() as cur:
        cur.register("zones_v", _zones_table(geometry))
        reader: pa.RecordBatchReader = cur.sql(sql, params=params).to_arrow_reader(batch_rows)
        yield from reader


def heatmap_value_column(metric: str, normalize: str) -> str:
    """The heatmap cells' value column, named with its unit."""
    if normalize == "percent":
        return "value_pct"
    unit = "s" if metric == "occupancy" else "visits"
    return f"value_{unit}_per_session" if normalize == "per_session" else f"value_{unit}"


def dataset_batches(
    db: AnalyticsDB,
    dataset: Dataset,
    filters: AnalyticsFilters,
    geometry: StoreGeometry,
    *,
    min_visit_s: float = DEFAULT_MIN_VISIT_S,
    cell_m: float = 1.0,
    metric: Metric = "occupancy",
    unique_sessions: bool = False,
    normalize: Normalize = "seconds",
    batch_rows: int = BATCH_ROWS,
) -> Iterator[pa.RecordBatch]:
    """The rows of one dataset as Arrow batches (trajectories stream straight from DuckDB)."""
    if dataset == "trajectories":
        where, params = filters.where("timezone('UTC', ts)")
        sql = f"""
        SELECT p.session_id, p.store_id, p.source, p.frame_index, p.t, p.ts, p.x, p.y,
            p.heading_deg, p.zone_id, z.zone_name, z.department, p.zone_confidence,
            p.position_sigma_m, p.dur_s, p.speed_mps
        FROM (SELECT * FROM points {where}) p LEFT JOIN zones_v z USING (zone_id)
        ORDER BY p.session_id, p.t, p.frame_index
        """
        yield from _query_batches(db, sql, params, geometry, batch_rows)
    elif dataset == "visits":
        cte, params = visits_cte(filters, min_visit_s)
        sql = (
            cte
            + """
        SELECT v.session_id, v.source, v.stay_index AS visit_index, v.zone_id, z.zone_name,
            z.department, v.prev_zone, timezone('UTC', v.start_ts) AS start_ts, v.start_t,
            v.end_t, v.duration_s, v.n_runs
        FROM v LEFT JOIN zones_v z USING (zone_id)
        ORDER BY v.session_id, v.stay_index
        """
        )
        yield from _query_batches(db, sql, params, geometry, batch_rows)
    elif dataset == "dwell":
        d = dwell(db, filters, geometry, min_visit_s=min_visit_s)
        rows = [r.model_dump() for r in d.zones]
        yield pa.RecordBatch.from_pylist(rows) if rows else pa.record_batch({"zone_id": []})
    elif dataset == "transitions":
        tr = transitions(db, filters, geometry, min_visit_s=min_visit_s)
        names = dict(zip(tr.zone_ids, tr.zone_names, strict=True))
        rows = [
            {
                "from_zone": t.from_zone,
                "from_name": names[t.from_zone],
                "to_zone": t.to_zone,
                "to_name": names[t.to_zone],
                "count": t.count,
                "probability": t.probability,
            }
            for t in tr.transitions
        ]
        schema = pa.schema(
            [
                ("from_zone", pa.int64()),
                ("from_name", pa.string()),
                ("to_zone", pa.int64()),
                ("to_name", pa.string()),
                ("count", pa.int64()),
                ("probability", pa.float64()),
            ]
        )
        yield pa.RecordBatch.from_pylist(rows, schema=schema)
    elif dataset == "heatmap":
        h = heatmap(
            db,
            filters,
            geometry,
            cell_m=cell_m,
            metric=metric,
            unique_sessions=unique_sessions,
            normalize=normalize,
        )
        ix = [i for _ in range(h.ny) for i in range(h.nx)]
        iy = [j for j in range(h.ny) for _ in range(h.nx)]
        yield pa.RecordBatch.from_pydict(
            {
                "ix": ix,
                "iy": iy,
                "x0_m": [i * h.cell_m for i in ix],
                "y0_m": [j * h.cell_m for j in iy],
                "x1_m": [(i + 1) * h.cell_m for i in ix],
                "y1_m": [(j + 1) * h.cell_m for j in iy],
                heatmap_value_column(h.metric, h.normalize): [
                    h.values[j][i] for i, j in zip(ix, iy, strict=True)
                ],
                "metric": [h.metric] * len(ix),
                "normalize": [h.normalize] * len(ix),
            }
        )
    else:
        raise ValueError(f"unknown dataset {dataset!r}; one of {', '.join(DATASETS)}")


OCCUPANCY_SCHEMA = pa.schema(
    [
        ("bucket", pa.string()),  # hour, weekday, weekday_hour or zone_hour
        ("weekday", pa.int64()),
        ("hour", pa.int64()),
        ("zone_id", pa.int64()),
        ("zone_name", pa.string()),
        ("sessions", pa.int64()),
        ("cart_hours", pa.float64()),
        ("dwell_s", pa.float64()),
    ]
)


def occupancy_batches(
    db: AnalyticsDB, filters: AnalyticsFilters, geometry: StoreGeometry
) -> Iterator[pa.RecordBatch]:
    """The occupancy view in long form: one row per hour of day, weekday, (weekday, hour) and
    (zone, hour), with the figures that bucket has (the others are empty)."""
    o = occupancy(db, filters, geometry)
    names = geometry.zone_map()
    empty = dict.fromkeys(OCCUPANCY_SCHEMA.names)
    rows = [
        {**empty, "bucket": "hour", "hour": r.key, **r.model_dump(exclude={"key"})}
        for r in o.by_hour
    ]
    rows += [
        {**empty, "bucket": "weekday", "weekday": r.key, **r.model_dump(exclude={"key"})}
        for r in o.by_weekday
    ]
    rows += [
        {**empty, "bucket": "weekday_hour", "weekday": d + 1, "hour": h, "sessions": n}
        for d, row in enumerate(o.weekday_hour_sessions)
        for h, n in enumerate(row)
    ]
    rows += [
        {
            **empty,
            "bucket": "zone_hour",
            "zone_id": zid,
            "zone_name": names[zid].name if zid in names else f"zone {zid}",
            "hour": h,
            "dwell_s": s,
        }
        for zid, row in zip(o.zone_ids, o.zone_hour_dwell_s, strict=True)
        for h, s in enumerate(row)
    ]
    yield pa.RecordBatch.from_pylist(rows, schema=OCCUPANCY_SCHEMA)


STOPS_SCHEMA = pa.schema(
    [
        ("zone_id", pa.int64()),
        ("zone_name", pa.string()),
        ("stops", pa.int64()),
        ("stop_s", pa.float64()),
        ("mean_stop_s", pa.float64()),
        ("median_stop_s", pa.float64()),
        ("sessions", pa.int64()),
        ("still_share", pa.float64()),
        ("min_stop_s", pa.float64()),
    ]
)


def stops_batches(
    db: AnalyticsDB,
    filters: AnalyticsFilters,
    geometry: StoreGeometry,
    *,
    min_stop_s: float = DEFAULT_MIN_STOP_S,
) -> Iterator[pa.RecordBatch]:
    """The stops view: one row per zone."""
    st = stops(db, filters, geometry, min_stop_s=min_stop_s)
    rows = [{**z.model_dump(), "min_stop_s": st.min_stop_s} for z in st.zones]
    yield pa.RecordBatch.from_pylist(rows, schema=STOPS_SCHEMA)


_PERIOD_FIELDS = ("total_s", "share_of_time", "visits", "mean_visit_s", "median_visit_s")
_PERIOD_FIELDS_2 = ("sessions", "reach")
COMPARE_SCHEMA = pa.schema(
    [
        ("zone_id", pa.int64()),
        ("zone_name", pa.string()),
        *[
            (f"{p}_{name}", pa.int64() if name in ("visits", "sessions") else pa.float64())
            for p in ("a", "b")
            for name in (*_PERIOD_FIELDS, *_PERIOD_FIELDS_2)
        ],
        ("total_s_diff", pa.float64()),
        ("share_diff", pa.float64()),
        ("visits_diff", pa.int64()),
        ("reach_diff", pa.float64()),
        ("median_visit_s_diff", pa.float64()),
        ("a_from", pa.date32()),
        ("a_to", pa.date32()),
        ("b_from", pa.date32()),
        ("b_to", pa.date32()),
    ]
)


def compare_batches(
    db: AnalyticsDB,
    filters: AnalyticsFilters,
    geometry: StoreGeometry,
    *,
    a: tuple[date | None, date | None],
    b: tuple[date | None, date | None],
    min_visit_s: float = DEFAULT_MIN_VISIT_S,
) -> Iterator[pa.RecordBatch]:
    """The period comparison: one row per zone, period A's and B's figures and B minus A."""
    c = compare(db, filters, geometry, a=a, b=b, min_visit_s=min_visit_s)
    rows = []
    for z in c.zones:
        row: dict[str, Any] = {"zone_id": z.zone_id, "zone_name": z.zone_name}
        for p, d in (("a", z.a), ("b", z.b)):
            row |= {f"{p}_{name}": getattr(d, name) for name in _PERIOD_FIELDS + _PERIOD_FIELDS_2}
        row |= z.model_dump(
            include={
                "total_s_diff",
                "share_diff",
                "visits_diff",
                "reach_diff",
                "median_visit_s_diff",
            }
        )
        row |= {"a_from": a[0], "a_to": a[1], "b_from": b[0], "b_to": b[1]}
        rows.append(row)
    yield pa.RecordBatch.from_pylist(rows, schema=COMPARE_SCHEMA)


ESTIMATE_SAMPLE_ROWS = 2000


def estimate_csv(
    db: AnalyticsDB,
    dataset: Literal["trajectories", "visits"],
    filters: AnalyticsFilters,
    geometry: StoreGeometry,
    *,
    min_visit_s: float = DEFAULT_MIN_VISIT_S,
) -> tuple[int, int]:
    """(rows, bytes) of a large export as CSV: the rows counted, the bytes measured on a sample
    of the real rows written exactly as the download writes them, then scaled."""
    if dataset == "trajectories":
        where, params = filters.where("timezone('UTC', ts)")
        sql = f"SELECT count(*) FROM points {where}"
    else:
        cte, params = visits_cte(filters, min_visit_s)
        sql = cte + " SELECT count(*) FROM v"
    with db.cursor() as cur:
        row = cur.execute(sql, params).fetchone()
    rows = int(row[0]) if row else 0
    if not rows:
        return 0, 0
    sample = dataset_batches(
        db, dataset, filters, geometry, min_visit_s=min_visit_s, batch_rows=ESTIMATE_SAMPLE_ROWS
    )
    first = next(iter(sample), None)
    if first is None or not first.num_rows:
        return rows, 0
    body = b"".join(csv_stream(iter([first])))
    header = body.index(b"\r\n") + 2
    per_row = (len(body) - header) / first.num_rows
    return rows, int(header + per_row * rows)


def escape_cell(value: Any) -> str:
    """One CSV cell: ISO timestamps, text that a spreadsheet would run as a formula quoted.

    The one formula guard of every CSV the product writes (the browser's `csvCell` in
    frontend/src/csv.ts follows the same rules; tests/analytics/csv_guard_cases.json holds
    the cases both are tested on).
    """
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, datetime | date):
        return value.isoformat()
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return ""
        return repr(value + 0.0)  # -0.0 reads "0.0"
    text = str(value)
    if text.startswith(FORMULA_PREFIXES):
        return "'" + text
    return text


Present = Callable[[Any], Any]


def _rounded(digits: int, scale: float = 1.0) -> Present:
    def f(v: Any) -> Any:
        if isinstance(v, float) and math.isfinite(v):
            return round(v * scale, digits) + 0.0
        return v

    return f


# CSV columns in the units a spreadsheet reader wants, the unit in the header: seconds to
# 0.1 s, metres to 1 cm, shares (0..1) as percent to 0.1 %. Parquet keeps full precision.
_RENAMED: dict[str, tuple[str, Present]] = {
    "t": ("t_s", _rounded(2)),
    "start_t": ("start_t_s", _rounded(1)),
    "end_t": ("end_t_s", _rounded(1)),
    "x": ("x_m", _rounded(2)),
    "y": ("y_m", _rounded(2)),
    "heading_deg": ("heading_deg", _rounded(1)),
    "speed_mps": ("speed_mps", _rounded(2)),
    "cart_hours": ("cart_hours", _rounded(3)),
    "zone_confidence": ("zone_confidence_pct", _rounded(1, 100.0)),
    "share_of_time": ("share_of_time_pct", _rounded(1, 100.0)),
    "probability": ("probability_pct", _rounded(1, 100.0)),
    "reach": ("reach_pct", _rounded(1, 100.0)),
    "still_share": ("still_share_pct", _rounded(1, 100.0)),
}
_SHARE_FIELDS = ("share_of_time", "reach", "share", "reach_diff", "share_diff")


def csv_column(name: str) -> tuple[str, Present]:
    """The CSV header and value rounding of one exported column."""
    if name in _RENAMED:
        return _RENAMED[name]
    for p in ("a_", "b_"):
        if name.startswith(p) and name[2:] in _RENAMED:
            head, f = _RENAMED[name[2:]]
            return p + head, f
    if name in _SHARE_FIELDS:
        return name + "_pct", _rounded(1, 100.0)
    if name.endswith("_pct"):
        return name, _rounded(2)
    if name.endswith("_s") or name.endswith("_s_diff"):
        return name, _rounded(1)
    if name.endswith("_m"):
        return name, _rounded(2)
    if name.startswith("value"):
        return name, _rounded(3)
    return name, lambda v: v


def csv_stream(batches: Iterator[pa.RecordBatch]) -> Iterator[bytes]:
    """UTF-8 CSV with a header row, one chunk per batch, so memory stays flat."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\r\n")
    present: list[Present] | None = None
    for batch in batches:
        if present is None:
            cols = [csv_column(n) for n in batch.schema.names]
            writer.writerow([escape_cell(h) for h, _ in cols])
            present = [f for _, f in cols]
        values = [
            [f(v) for v in c.to_pylist()] for f, c in zip(present, batch.columns, strict=True)
        ]
        for row in zip(*values, strict=True):
            writer.writerow([escape_cell(v) for v in row])
        yield buf.getvalue().encode("utf-8")
        buf.seek(0)
        buf.truncate()
    if present is None:
        yield b""


def parquet_stream(batches: Iterator[pa.RecordBatch], chunk: int = 1 << 20) -> Iterator[bytes]:
    """A Parquet file written to a spooled temp file (its footer comes last), then streamed."""
    with tempfile.SpooledTemporaryFile(max_size=64 << 20) as tmp:
        writer: pq.ParquetWriter | None = None
        for batch in batches:
            if writer is None:
                writer = pq.ParquetWriter(tmp, batch.schema, compression="zstd")
            writer.write_batch(batch)
        if writer is None:
            writer = pq.ParquetWriter(tmp, pa.schema([]), compression="zstd")
        writer.close()
        tmp.seek(0)
        while data := tmp.read(chunk):
            yield data
