"""The shared domain library: what the worker and the API agree on, with no database or web code.

Modules: ``spec`` (a store as data), ``trajectory`` (the point table: schema, builder,
Parquet writer), ``zones`` (which zone a point is in), ``dwell`` (time per zone). It imports
only numpy, pyarrow and pydantic; ``lint-imports`` (pyproject ``[tool.importlinter]``) holds
every other package of ``backend`` and all of ``worker`` out of it, and holds the worker's
offline parts (``worker.sim``, ``worker.localize``, ``worker.train``, ``worker.scene``) to it
as their only way into ``backend``. See docs/architecture.md.
"""
