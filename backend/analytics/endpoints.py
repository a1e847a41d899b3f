"""Analytics routes: thin wrappers over the DuckDB views (sync defs run in FastAPI's thread pool)."""

from __future__ import annotations

from collections.abc import Iterator
from datetime import date, timedelta
from typing import Annotated, Any, Literal
from zoneinfo import ZoneInfo

import pyarrow as pa
from fastapi import APIRouter, Depends, HTTPException, Path, Query, Request
from fastapi.responses import StreamingResponse
from pydantic import BaseModel, ValidationError

from backend.analytics.compare import compare
from backend.analytics.db import AnalyticsDB
from backend.analytics.dwell import DEFAULT_MIN_VISIT_S, dwell
from backend.analytics.exports import (
    DATASETS,
    compare_batches,
    csv_stream,
    dataset_batches,
    estimate_csv,
    occupancy_batches,
    parquet_stream,
    stops_batches,
)
from backend.analytics.figures import (
    figure_json,
    heatmap_figure_json,
    sankey_figure,
    transition_matrix_figure,
)
from backend.analytics.filters import DEFAULT_SOURCES, AnalyticsFilters, Source
from backend.analytics.heatmap import Metric, Normalize, heatmap
from backend.analytics.occupancy import occupancy
from backend.analytics.schemas import (
    CompareResult,
    DwellResult,
    ExportEstimate,
    HeatmapGrid,
    OccupancyResult,
    StopsResult,
    StoreGeometry,
    TransitionsResult,
)
from backend.analytics.stops import DEFAULT_MIN_STOP_S, stops
from backend.analytics.transitions import transitions
from backend.api.deps import Analytics, DbSession

router = APIRouter(prefix="/api/analytics", tags=["analytics"])


class PlotlyFigure(BaseModel):
    """A plotly figure as JSON (`Plotly.newPlot(el, data, layout)`)."""

    data: list[dict[str, Any]]
    layout: dict[str, Any]


def get_store_spec_for(request: Request, store_id: str, db: DbSession) -> StoreGeometry:
    """The store's geometry from the metadata DB (404 if the store does not exist)."""
    from backend.stores.service import get_store_spec

    try:
        spec = get_store_spec(db, store_id)
    except LookupError as exc:
        raise HTTPException(404, f"no store {store_id!r}") from exc
    return StoreGeometry.from_spec(spec, store_id)


def common_filters(
    store_id: Annotated[str, Query(min_length=1, max_length=64)],
    date_from: date | None = None,
    date_to: date | None = None,
    hours: Annotated[list[int] | None, Query(description="UTC hours 0..23")] = None,
    weekdays: Annotated[list[int] | None, Query(description="ISO weekdays 1..7")] = None,
    session_ids: Annotated[list[str] | None, Query()] = None,
    sources: Annotated[
        list[Source] | None,
        Query(description="data sources; default: localized (real) sessions only"),
    ] = None,
    tz: Annotated[
        str, Query(max_length=64, description="IANA time zone of days and hours")
    ] = "UTC",
) -> AnalyticsFilters:
    """The filters every analytics route takes, as query parameters."""
    try:
        return AnalyticsFilters(
            store_id=store_id,
            date_from=date_from,
            date_to=date_to,
            hours=hours,
            weekdays=weekdays,
            session_ids=session_ids,
            # real data by default; sessions named by id are shown whatever their source
            sources=sources or (None if session_ids else list(DEFAULT_SOURCES)),
            tz=tz,
        )
    except ValidationError as exc:
        raise HTTPException(422, exc.errors(include_url=False, include_context=False)) from exc


Filters = Annotated[AnalyticsFilters, Depends(common_filters)]
Geometry = Annotated[StoreGeometry, Depends(get_store_spec_for)]
Period = tuple[date, date]
MinVisit = Annotated[float, Query(ge=0, le=3600, description="pass-through threshold (s)")]


@router.get("/dwell", response_model=DwellResult)
def get_dwell(
    f: Filters, geo: Geometry, analytics: Analytics, min_visit_s: MinVisit = DEFAULT_MIN_VISIT_S
) -> DwellResult:
    """Dwell per zone: time, share, visits, mean/median visit, reach."""
    return dwell(analytics, f, geo, min_visit_s=min_visit_s)


@router.get("/heatmap", response_model=HeatmapGrid | PlotlyFigure)
def get_heatmap(
    f: Filters,
    geo: Geometry,
    analytics: Analytics,
    cell_m: Annotated[float, Query(ge=0.05, le=50)] = 1.0,
    metric: Metric = "occupancy",
    unique_sessions: bool = False,
    normalize: Normalize = "seconds",
    percentile: Annotated[float, Query(gt=0, le=100)] = 99.0,
    format: Literal["grid", "figure"] = "grid",
) -> HeatmapGrid | PlotlyFigure:
    """Occupancy or visits grid over the store; `format=figure` gives the plotly figure."""
    grid = heatmap(
        analytics,
        f,
        geo,
        cell_m=cell_m,
        metric=metric,
        unique_sessions=unique_sessions,
        normalize=normalize,
        percentile=percentile,
    )
    if format == "figure":
        return PlotlyFigure(**heatmap_figure_json(grid, geo))
    return grid


@router.get("/transitions", response_model=TransitionsResult)
def get_transitions(
    f: Filters, geo: Geometry, analytics: Analytics, min_visit_s: MinVisit = DEFAULT_MIN_VISIT_S
) -> TransitionsResult:
    """Zone-to-zone counts and row probabilities, entry and exit zones."""
    return transitions(analytics, f, geo, min_visit_s=min_visit_s)


@router.get("/transitions/figure", response_model=PlotlyFigure)
def get_transitions_figure(
    f: Filters,
    geo: Geometry,
    analytics: Analytics,
    kind: Literal["matrix", "sankey"] = "matrix",
    min_visit_s: MinVisit = DEFAULT_MIN_VISIT_S,
) -> PlotlyFigure:
    """The transition matrix heatmap or the Sankey diagram as a plotly figure."""
    tr = transitions(analytics, f, geo, min_visit_s=min_visit_s)
    fig = transition_matrix_figure(tr) if kind == "matrix" else sankey_figure(tr, geo)
    return PlotlyFigure(**figure_json(fig))


@router.get("/occupancy", response_model=OccupancyResult)
def get_occupancy(f: Filters, geo: Geometry, analytics: Analytics) -> OccupancyResult:
    """Active sessions, cart-hours and zone dwell by hour of day and weekday (in `tz`)."""
    return occupancy(analytics, f, geo)


@router.get("/stops", response_model=StopsResult)
def get_stops(
    f: Filters,
    geo: Geometry,
    analytics: Analytics,
    min_stop_s: Annotated[float, Query(ge=0, le=3600)] = DEFAULT_MIN_STOP_S,
) -> StopsResult:
    """Stops (cart standing still) per zone."""
    return stops(analytics, f, geo, min_stop_s=min_stop_s)


COMPARE_DAYS = 7


def default_periods(db: AnalyticsDB, f: AnalyticsFilters) -> tuple[Period, Period]:
    """The last 7 days with data (up to `date_to` when set) against the 7 days before them."""
    where, params = f.where("start_ts", time=False)
    with db.cursor() as cur:
        row = cur.execute(f"SELECT max(start_ts) FROM ingested_sessions {where}", params).fetchone()
    latest = row[0] if row else None
    last = latest.astimezone(ZoneInfo(f.tz)).date() if latest is not None else date.today()
    if f.date_to is not None:
        last = min(last, f.date_to)
    week = timedelta(days=COMPARE_DAYS)
    b = (last - week + timedelta(days=1), last)
    return (b[0] - week, b[1] - week), b


def _periods(
    db: AnalyticsDB,
    f: AnalyticsFilters,
    a_from: date | None,
    a_to: date | None,
    b_from: date | None,
    b_to: date | None,
) -> tuple[Period, Period]:
    given = [a_from, a_to, b_from, b_to]
    if all(d is None for d in given):
        return default_periods(db, f)
    if any(d is None for d in given):
        raise HTTPException(422, "give all four of a_from, a_to, b_from, b_to, or none of them")
    assert a_from and a_to and b_from and b_to
    if a_from > a_to or b_from > b_to:
        raise HTTPException(422, "each period must end on or after its start")
    return (a_from, a_to), (b_from, b_to)


@router.get("/compare", response_model=CompareResult)
def get_compare(
    f: Filters,
    geo: Geometry,
    analytics: Analytics,
    a_from: date | None = None,
    a_to: date | None = None,
    b_from: date | None = None,
    b_to: date | None = None,
    min_visit_s: MinVisit = DEFAULT_MIN_VISIT_S,
) -> CompareResult:
    """Dwell and headline figures of period A and period B side by side (B minus A).

    Without periods: the last 7 days with data against the 7 days before them.
    """
    a, b = _periods(analytics, f, a_from, a_to, b_from, b_to)
    return compare(analytics, f, geo, a=a, b=b, min_visit_s=min_visit_s)


ExportFormat = Annotated[Literal["csv", "parquet"], Path()]
EXPORT_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"content": {"text/csv": {}, "application/vnd.apache.parquet": {}}}
}


def _export(
    batches: Iterator[pa.RecordBatch], store_id: str, name: str, fmt: str
) -> StreamingResponse:
    headers = {"Content-Disposition": f'attachment; filename="{store_id}-{name}.{fmt}"'}
    if fmt == "csv":
        return StreamingResponse(
            csv_stream(batches), media_type="text/csv; charset=utf-8", headers=headers
        )
    return StreamingResponse(
        parquet_stream(batches), media_type="application/vnd.apache.parquet", headers=headers
    )


@router.get("/export/{dataset}/estimate", response_model=ExportEstimate)
def get_export_estimate(
    f: Filters,
    geo: Geometry,
    analytics: Analytics,
    dataset: Annotated[Literal["trajectories", "visits"], Path()],
    min_visit_s: MinVisit = DEFAULT_MIN_VISIT_S,
) -> ExportEstimate:
    """Rows and CSV size of the large exports with these filters (shown before downloading)."""
    rows, size = estimate_csv(analytics, dataset, f, geo, min_visit_s=min_visit_s)
    return ExportEstimate(dataset=dataset, rows=rows, csv_bytes=size)


# The views' own exports come before the generic route, which would take their names.
@router.get("/export/occupancy.{fmt}", response_class=StreamingResponse, responses=EXPORT_RESPONSES)
def get_export_occupancy(
    f: Filters, geo: Geometry, analytics: Analytics, fmt: ExportFormat
) -> StreamingResponse:
    """The occupancy view (hours, weekdays, weekday x hour, zone x hour) as CSV or Parquet."""
    return _export(occupancy_batches(analytics, f, geo), f.store_id, "occupancy", fmt)


@router.get("/export/stops.{fmt}", response_class=StreamingResponse, responses=EXPORT_RESPONSES)
def get_export_stops(
    f: Filters,
    geo: Geometry,
    analytics: Analytics,
    fmt: ExportFormat,
    min_stop_s: Annotated[float, Query(ge=0, le=3600)] = DEFAULT_MIN_STOP_S,
) -> StreamingResponse:
    """Stops per zone as CSV or Parquet."""
    batches = stops_batches(analytics, f, geo, min_stop_s=min_stop_s)
    return _export(batches, f.store_id, "stops", fmt)


@router.get("/export/compare.{fmt}", response_class=StreamingResponse, responses=EXPORT_RESPONSES)
def get_export_compare(
    f: Filters,
    geo: Geometry,
    analytics: Analytics,
    fmt: ExportFormat,
    a_from: date | None = None,
    a_to: date | None = None,
    b_from: date | None = None,
    b_to: date | None = None,
    min_visit_s: MinVisit = DEFAULT_MIN_VISIT_S,
) -> StreamingResponse:
    """The period comparison per zone (A, B, B minus A) as CSV or Parquet."""
    a, b = _periods(analytics, f, a_from, a_to, b_from, b_to)
    batches = compare_batches(analytics, f, geo, a=a, b=b, min_visit_s=min_visit_s)
    return _export(batches, f.store_id, "compare", fmt)


@router.get(
    "/export/{dataset}.{fmt}",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/csv": {}, "application/vnd.apache.parquet": {}}}},
)
def get_export(
    f: Filters,
    geo: Geometry,
    analytics: Analytics,
    dataset: Annotated[
        Literal["trajectories", "visits", "dwell", "transitions", "heatmap"],
        Path(description=", ".join(DATASETS)),
    ],
    fmt: ExportFormat,
    min_visit_s: MinVisit = DEFAULT_MIN_VISIT_S,
    cell_m: Annotated[float, Query(ge=0.05, le=50)] = 1.0,
    metric: Metric = "occupancy",
    unique_sessions: bool = False,
    normalize: Normalize = "seconds",
) -> StreamingResponse:
    """One dataset with the views' filters, streamed as CSV or Parquet."""
    batches = dataset_batches(
        analytics,
        dataset,
        f,
        geo,
        min_visit_s=min_visit_s,
        cell_m=cell_m,
        metric=metric,
        unique_sessions=unique_sessions,
        normalize=normalize,
    )
    return _export(batches, f.store_id, dataset, fmt)
