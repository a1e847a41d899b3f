"""Dwell per zone: how long each point of a session holds, and the seconds that adds up per zone.

One rule, three callers (DuckDB ingest ``backend.analytics.ingest``, the localization bench's
dwell error ``worker.localize.bench``, the generator's ground-truth ``dwell.json`` in
``worker.sim.sessions``):

* a point holds from its own ``t`` until the session's next point;
* analytics cap that hold at ``MAX_POINT_GAP_S`` (a gap in the video is not dwell) and give the
  session's last point 0 s; the bench and the ground truth compare whole sessions sampled at a
  fixed rate, so they pass ``max_gap_s=None`` and let the last point hold until ``end``;
* a point with ``zone_id < 0`` ("no zone": outside every zone polygon, or not localized) counts
  for no zone: its time is left out of every zone's dwell, never given to a neighbour. A dwell
  error against ground truth therefore counts such time as missed.
"""

from __future__ import annotations

import numpy as np

MAX_POINT_GAP_S = 2.0


def point_durations(
    t: np.ndarray,
    *,
    last: np.ndarray | None = None,
    end: float | None = None,
    max_gap_s: float | None = MAX_POINT_GAP_S,
) -> np.ndarray:
    """Seconds each point holds.

    ``t`` is one session's times in order, or several sessions back to back with ``last``
    marking each session's final point. That final point holds 0 s, or until ``end`` (one
    session only). ``max_gap_s`` caps every hold (``None``: no cap)."""
    t = np.asarray(t, np.float64)
    dur = np.zeros(len(t))
    dur[:-1] = t[1:] - t[:-1]
    if last is not None:
        dur[last] = 0.0
    if end is not None and len(t):
        dur[-1] = max(float(end) - float(t[-1]), 0.0)
    if max_gap_s is not None:
        dur = np.minimum(dur, max_gap_s)
    return dur


def dwell_by_zone(
    t: np.ndarray,
    zone: np.ndarray,
    n_zones: int,
    *,
    end: float | None = None,
    max_gap_s: float | None = MAX_POINT_GAP_S,
) -> np.ndarray:
    """Seconds per zone id ``0..n_zones-1`` of one session; points with ``zone < 0`` count for none."""
    hold = point_durations(t, end=end, max_gap_s=max_gap_s)
    zone = np.asarray(zone, np.int64)
    keep = (zone >= 0) & (zone < n_zones)
    return np.bincount(zone[keep], weights=hold[keep], minlength=n_zones)[:n_zones]
