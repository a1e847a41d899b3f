"""Read one session's trajectory points from DuckDB."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from backend.analytics.db import AnalyticsDB
from backend.analytics.exports import escape_cell
from backend.domain.trajectory import COLUMNS

POINT_SQL = f"SELECT {', '.join(COLUMNS)} FROM points WHERE session_id = ? ORDER BY frame_index"


def trajectory_columns(analytics: AnalyticsDB, session_id: str) -> dict[str, list[Any]] | None:
    """The session's points as column lists, or None if it is not ingested."""
    with analytics.cursor() as cur:
        rel = cur.execute(POINT_SQL, [session_id])
        rows = rel.fetchall()
    if not rows:
        return None
    cols = list(zip(*rows, strict=True))
    return {name: list(values) for name, values in zip(COLUMNS, cols, strict=True)}


def trajectory_columns_from_file(
    analytics: AnalyticsDB, path: Path, session_id: str
) -> dict[str, list[Any]] | None:
    """The points of a session that is not in analytics (held for review) from its Parquet
    file, in the same columns as `trajectory_columns`; None if the file has none of its points."""
    sql = (
        f"SELECT {', '.join(COLUMNS)} FROM read_parquet(?) WHERE session_id = ? "
        "ORDER BY frame_index"
    )
    with analytics.cursor() as cur:
        rows = cur.execute(sql, [str(path), session_id]).fetchall()
    if not rows:
        return None
    cols = list(zip(*rows, strict=True))
    return {name: list(values) for name, values in zip(COLUMNS, cols, strict=True)}


def trajectory_csv(
    analytics: AnalyticsDB, session_id: str, chunk_rows: int = 5000
) -> Iterator[str]:
    """CSV text of the session's points, header first, ISO timestamps, in chunks."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    with analytics.cursor() as cur:
        cur.execute(POINT_SQL, [session_id])
        while True:
            rows = cur.fetchmany(chunk_rows)
            if not rows:
                break
            for row in rows:
                w.writerow([escape_cell(v) for v in row])
            yield buf.getvalue()
            buf.seek(0)
            buf.truncate()
    if buf.getvalue():
        yield buf.getvalue()
