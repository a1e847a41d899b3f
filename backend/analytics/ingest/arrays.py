"""Segment arithmetic over arrays sorted by session and time: flags, runs and their sums."""

from __future__ import annotations

import numpy as np
import pyarrow as pa


def per_session_index(change: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """1-based running count of `change` flags, restarting at each session."""
    cs = np.cumsum(change, dtype=np.int64)
    base = np.repeat(cs[starts] - 1, lengths)
    return (cs - base).astype(np.int32)


def flip(values: np.ndarray, new_session: np.ndarray) -> np.ndarray:
    """True where a value differs from the previous one or a session starts."""
    out = new_session.copy()
    out[1:] |= values[1:] != values[:-1]
    return out


def segment_starts(flags: np.ndarray) -> np.ndarray:
    """Start index of each segment (flags mark a segment's first row)."""
    return np.flatnonzero(flags)


def group_dense(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct keys in ascending order and each row's group number (bincount when dense)."""
    n = len(key)
    if n == 0:
        return key[:0], np.zeros(0, dtype=np.int64)
    top = int(key.max()) + 1
    if top <= 4 * n + (1 << 20):
        present = np.bincount(key, minlength=top) > 0
        uniq = np.flatnonzero(present)
        rank = np.cumsum(present) - 1
        return uniq, rank[key]
    uniq, inverse = np.unique(key, return_inverse=True)
    return uniq, inverse.ravel()


def naive_ts(us: np.ndarray) -> pa.Array:
    return pa.array(us, pa.timestamp("us"))


def segment_stops(starts: np.ndarray, n: int) -> np.ndarray:
    """End (exclusive) of each segment given the starts of segments covering [0, n)."""
    return np.append(starts[1:], n) if len(starts) else starts.copy()


def segment_sums(v: np.ndarray, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """Sum of v[start:stop] for each (start, stop), start < stop, starts ascending."""
    if len(starts) == 0:
        return np.zeros(0)
    idx = np.empty(2 * len(starts), dtype=np.int64)
    idx[0::2], idx[1::2] = starts, stops
    return np.add.reduceat(np.append(v, 0.0), idx)[0::2]
