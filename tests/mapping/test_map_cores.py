"""`egocart bench map-cores` names its configurations as SLOTSxTHREADS[:PROCESS_THREADS], and a
segment process gets the OpenMP / BLAS threads the environment names (1 by default)."""

from __future__ import annotations

import click
import pytest

from worker.mapping.cores_bench import parse_config
from worker.mapping.segments import SEGMENT_THREADS_ENV, segment_threads


def test_configurations_are_read_and_nonsense_is_refused() -> None:
    assert parse_config("1x2") == (1, 2, 1)
    assert parse_config("2X1") == (2, 1, 1)
    assert parse_config("1x2:2") == (1, 2, 2)
    for bad in ("2", "0x2", "1x", "ax2", "1x2:", "1x2:0"):
        with pytest.raises(click.BadParameter, match="SLOTSxTHREADS"):
            parse_config(bad)


def test_a_segment_process_has_one_thread_unless_told(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(SEGMENT_THREADS_ENV, raising=False)
    assert segment_threads() == 1
    monkeypatch.setenv(SEGMENT_THREADS_ENV, "2")
    assert segment_threads() == 2
    monkeypatch.setenv(SEGMENT_THREADS_ENV, "two")
    assert segment_threads() == 1
