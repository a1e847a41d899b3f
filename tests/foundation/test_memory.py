"""Long-running processes fix glibc's mmap threshold, so large uploads do not grow the heap."""

from __future__ import annotations

import platform

import pytest

from backend.core.memory import fix_malloc_thresholds


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="a glibc setting")
def test_the_mmap_threshold_is_fixed_on_glibc() -> None:
    assert fix_malloc_thresholds() is True
