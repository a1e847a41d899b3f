"""Typed inputs and results of the analytics views (they become the OpenAPI schema)."""

from __future__ import annotations

from pydantic import BaseModel, Field

from backend.analytics.filters import AnalyticsFilters
from backend.domain.spec import StoreSpec


class ZoneInfo(BaseModel):
    """What analytics needs of a zone: ids come from the store spec, never from the DuckDB."""

    id: int
    name: str
    department: str
    color: str
    polygon: list[tuple[float, float]] = Field(default_factory=list)


class StoreGeometry(BaseModel):
    """The store's metre extent, zones and floor plan URL (for figures)."""

    store_id: str
    width_m: float
    height_m: float
    zones: list[ZoneInfo]
    floorplan_url: str | None = None

    @classmethod
    def from_spec(cls, spec: StoreSpec, store_id: str | None = None) -> StoreGeometry:
        """Geometry from a StoreSpec; the floor plan is served by the stores API."""
        sid = store_id or spec.slug
        return cls(
            store_id=sid,
            width_m=spec.width_m,
            height_m=spec.height_m,
            zones=[
                ZoneInfo(
                    id=z.id,
                    name=z.name,
                    department=z.department,
                    color=z.color,
                    polygon=list(z.polygon),
                )
                for z in sorted(spec.zones, key=lambda z: z.id)
            ],
            floorplan_url=f"/api/stores/{sid}/floorplan.png" if spec.floorplan else None,
        )

    def zone_map(self) -> dict[int, ZoneInfo]:
        return {z.id: z for z in self.zones}


class DwellRow(BaseModel):
    zone_id: int
    zone_name: str
    department: str
    color: str
    total_s: float = Field(description="time in the zone over visits above the threshold")
    share_of_time: float = Field(description="total_s / time in all zones, 0..1")
    visits: int = Field(description="entries (consecutive runs merged once pass-throughs drop)")
    mean_visit_s: float | None
    median_visit_s: float | None
    sessions: int
    reach: float = Field(description="sessions that visited / sessions active in the filter, 0..1")


class DwellResult(BaseModel):
    filters: AnalyticsFilters
    min_visit_s: float
    sessions: int = Field(description="sessions active in the filter")
    total_s: float
    zones: list[DwellRow]


class HeatmapGrid(BaseModel):
    filters: AnalyticsFilters
    metric: str
    normalize: str
    unique_sessions: bool
    cell_m: float
    x0: float = 0.0
    y0: float = 0.0
    nx: int
    ny: int
    extent: tuple[float, float, float, float] = Field(description="x0, x1, y0, y1 in metres")
    values: list[list[float]] = Field(description="values[row][col], row 0 at y0 (bottom)")
    sessions: int
    color_max: float = Field(description="robust colour cap: the percentile of non-zero cells")
    percentile: float
    max_value: float
    total: float


class TransitionRow(BaseModel):
    from_zone: int
    to_zone: int
    count: int
    probability: float = Field(description="count / transitions leaving from_zone")


class ZoneCount(BaseModel):
    zone_id: int
    zone_name: str
    count: int
    share: float


class TransitionsResult(BaseModel):
    filters: AnalyticsFilters
    min_visit_s: float
    zone_ids: list[int]
    zone_names: list[str]
    counts: list[list[int]] = Field(description="counts[i][j]: from zone_ids[i] to zone_ids[j]")
    probabilities: list[list[float]]
    transitions: list[TransitionRow]
    entries: list[ZoneCount]
    exits: list[ZoneCount]
    sessions: int


class HourRow(BaseModel):
    key: int = Field(description="hour of day 0..23 or ISO weekday 1..7")
    sessions: int
    cart_hours: float
    dwell_s: float


class OccupancyResult(BaseModel):
    filters: AnalyticsFilters
    by_hour: list[HourRow]
    by_weekday: list[HourRow]
    weekday_hour_sessions: list[list[int]] = Field(description="[weekday-1][hour] sessions")
    zone_ids: list[int]
    zone_hour_dwell_s: list[list[float]] = Field(description="[zone][hour] dwell seconds")


class StopRow(BaseModel):
    zone_id: int
    zone_name: str
    stops: int
    stop_s: float
    mean_stop_s: float | None
    median_stop_s: float | None
    sessions: int
    still_share: float = Field(description="time standing still / time in the zone, 0..1")


class StopsResult(BaseModel):
    filters: AnalyticsFilters
    min_stop_s: float
    stop_speed_mps: float
    zones: list[StopRow]
    total_stops: int


class CompareRow(BaseModel):
    zone_id: int
    zone_name: str
    a: DwellRow
    b: DwellRow
    total_s_diff: float
    share_diff: float
    visits_diff: int
    reach_diff: float
    median_visit_s_diff: float | None


class PeriodSummary(BaseModel):
    date_from: str | None
    date_to: str | None
    sessions: int
    total_s: float
    mean_session_s: float | None
    transitions: int


class CompareResult(BaseModel):
    filters: AnalyticsFilters
    min_visit_s: float
    a: PeriodSummary
    b: PeriodSummary
    zones: list[CompareRow]


class ExportEstimate(BaseModel):
    """How big a download will be, before it starts."""

    dataset: str
    rows: int
    csv_bytes: int = Field(description="measured on a sample of the rows, scaled to all of them")
