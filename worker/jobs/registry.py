"""Job kinds and their handlers ("module:function"), resolved in the child process."""

from __future__ import annotations

import importlib
from collections.abc import Callable

from backend.core.settings import Settings
from worker.jobs.context import JobContext

BUILTIN: dict[str, str] = {
    "localize": "worker.jobs.localize:run",
    "map": "worker.jobs.map:run",
}


def handlers(settings: Settings) -> dict[str, str]:
    """Built-in kinds plus EGOCART_JOB_HANDLERS ("kind=module:function,...")."""
    out = dict(BUILTIN)
    for item in filter(None, (p.strip() for p in settings.job_handlers.split(","))):
        kind, _, target = item.partition("=")
        if not target or ":" not in target:
            raise ValueError(f"bad EGOCART_JOB_HANDLERS entry {item!r}; want kind=module:function")
        out[kind.strip()] = target.strip()
    return out


def resolve(settings: Settings, kind: str) -> Callable[[JobContext], None]:
    target = handlers(settings).get(kind)
    if target is None:
        raise LookupError(f"unknown job kind {kind!r}")
    module, _, attr = target.partition(":")
    fn: Callable[[JobContext], None] = getattr(importlib.import_module(module), attr)
    return fn
