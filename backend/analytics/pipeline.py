"""The ingest pipeline: one thread reads and derives the next batch while this one is written."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar

B = TypeVar("B")
P = TypeVar("P")


def run_pipelined(
    batches: Iterable[B], prepare: Callable[[B], P], write: Callable[[P], int]
) -> int:
    """`write(prepare(b))` for each non-empty batch in order, preparing the next one on a
    background thread meanwhile (both release the GIL). Batches before a failing one stay
    written; returns the sum of what `write` returned."""
    total = 0
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="ingest-prepare") as pool:
        it = iter(b for b in batches if b)
        first = next(it, None)
        if first is None:
            return 0
        pending: Future[P] = pool.submit(prepare, first)
        try:
            while True:
                batch = pending.result()
                nxt = next(it, None)
                if nxt is not None:
                    pending = pool.submit(prepare, nxt)
                total += write(batch)
                if nxt is None:
                    return total
        finally:
            pending.cancel()
