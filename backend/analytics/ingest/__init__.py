"""Ingest: per-point columns and derived tables, computed once, vectorized over a batch (numpy on Arrow).

DuckDB window passes over the points cost about 2 CPU-seconds per million points (measured
on the 2-core dev machine), half the ingest goal; the same sequential logic in numpy over
sorted arrays costs a tenth of that. The derived tables (`derive_tables`) are segment
reductions over the same sorted arrays, inserted into DuckDB as Arrow tables; the definitions
are those in `definitions.py` and `visits.py`.

Modules: `points` (`derive_points`: per-point columns), `tables` (`derive_tables`: one function
per derived table), `cells` and `stays` (the two larger tables), `arrays` (segment arithmetic).
"""

from backend.analytics.ingest.cells import MAX_EARLIER_HOURS
from backend.analytics.ingest.points import HOUR_US, derive_points
from backend.analytics.ingest.tables import derive_tables

__all__ = ["HOUR_US", "MAX_EARLIER_HOURS", "derive_points", "derive_tables"]
