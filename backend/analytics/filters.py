"""The filters every analytics view takes, and their SQL WHERE clause with bound parameters."""

from __future__ import annotations

from datetime import date, datetime, time, timedelta
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from pydantic import BaseModel, Field, field_validator

from backend.domain.trajectory import Source

# What the API and the dashboard show when no source is asked for: real (localized) sessions
# only. Simulated and ground-truth data are opt-in, and a page that includes them says so.
DEFAULT_SOURCES: tuple[Source, ...] = ("localized",)


class AnalyticsFilters(BaseModel):
    """Store, date range (inclusive), hours of day, ISO weekdays, sessions and data sources.

    Days, hours and weekdays are in `tz` (an IANA time zone, default UTC). Time is bucketed
    by UTC hour at ingest, so in a zone whose offset is not whole hours a bucket counts in the
    local hour it starts in.
    """

    store_id: str = Field(min_length=1, max_length=64)
    date_from: date | None = Field(None, description="first day included")
    date_to: date | None = Field(None, description="last day included")
    hours: list[int] | None = Field(None, description="hours of day 0..23; empty/None = all")
    weekdays: list[int] | None = Field(None, description="ISO weekdays 1=Mon..7=Sun")
    session_ids: list[str] | None = Field(None, max_length=10_000)
    sources: list[Source] | None = Field(None, description="default: every source")
    tz: str = Field("UTC", max_length=64, description="IANA time zone of days and hours")

    @field_validator("tz")
    @classmethod
    def _tz(cls, v: str) -> str:
        try:
            ZoneInfo(v)
        except (ZoneInfoNotFoundError, ValueError) as exc:
            raise ValueError(f"unknown time zone {v!r}") from exc
        return v

    @property
    def has_time_filter(self) -> bool:
        """Whether days, hours or weekdays cut the data (else every hour of a session counts)."""
        return bool(
            self.date_from is not None or self.date_to is not None or self.hours or self.weekdays
        )

    def local(self, ts_expr: str) -> tuple[str, list[object]]:
        """A naive-UTC TIMESTAMP expression as local time in `tz` (with its parameters)."""
        if self.tz in ("UTC", "Etc/UTC"):
            return ts_expr, []
        return f"timezone(?, CAST({ts_expr} AS TIMESTAMPTZ))", [self.tz]

    @field_validator("hours")
    @classmethod
    def _hours(cls, v: list[int] | None) -> list[int] | None:
        if v and any(h < 0 or h > 23 for h in v):
            raise ValueError("hours must be 0..23")
        return sorted(set(v)) if v else None

    @field_validator("weekdays")
    @classmethod
    def _weekdays(cls, v: list[int] | None) -> list[int] | None:
        if v and any(d < 1 or d > 7 for d in v):
            raise ValueError("weekdays must be 1 (Monday) .. 7 (Sunday)")
        return sorted(set(v)) if v else None

    def with_dates(self, date_from: date | None, date_to: date | None) -> AnalyticsFilters:
        """The same filters over another date range (period comparison)."""
        return self.model_copy(update={"date_from": date_from, "date_to": date_to})

    def where(
        self, ts_col: str = "start_ts", alias: str = "", *, time: bool = True
    ) -> tuple[str, list[object]]:
        """`WHERE ...` over a table with store_id, source, session_id and a UTC TIMESTAMP column.

        Only the placeholders are formatted into the SQL; every value is a bound parameter.
        `ts_col` and `alias` are code constants of the calling module, never user input.
        With `time=False` only the store, source and session filters apply.
        """
        p = f"{alias}." if alias else ""
        ts, ts_params = self.local(f"{p}{ts_col}")
        clauses = [f"{p}store_id = ?"]
        params: list[object] = [self.store_id]
        if self.sources:
            clauses.append(f"list_contains(?, {p}source)")
            params.append(list(self.sources))
        if self.session_ids:
            clauses.append(f"list_contains(?, {p}session_id)")
            params.append(list(self.session_ids))
        if not time:
            return "WHERE " + " AND ".join(clauses), params
        if self.date_from is not None:
            clauses.append(f"{ts} >= ?")
            params += [*ts_params, _midnight(self.date_from)]
        if self.date_to is not None:
            clauses.append(f"{ts} < ?")
            params += [*ts_params, _midnight(self.date_to + timedelta(days=1))]
        if self.hours:
            clauses.append(f"list_contains(?, CAST(hour({ts}) AS INTEGER))")
            params += [list(self.hours), *ts_params]
        if self.weekdays:
            clauses.append(f"list_contains(?, CAST(isodow({ts}) AS INTEGER))")
            params += [list(self.weekdays), *ts_params]
        return "WHERE " + " AND ".join(clauses), params


def _midnight(d: date) -> datetime:
    return datetime.combine(d, time(0))
