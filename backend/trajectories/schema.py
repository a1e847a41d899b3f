"""Alias of ``backend.domain.trajectory`` for older imports; new code imports the domain."""

from backend.domain.trajectory import COLUMNS, POINT_SCHEMA, SOURCES, write_parquet_atomic

__all__ = ["COLUMNS", "POINT_SCHEMA", "SOURCES", "write_parquet_atomic"]
