"""Definitions every metric shares (`reference.py`, the pandas baseline, follows them too).

- A point's duration is the time until the session's next point, capped at
  `MAX_POINT_GAP_S` so a gap in the video does not count as dwell; the last point lasts 0 s
  (`backend.domain.dwell.point_durations`, shared with the worker's bench and ground truth).
  Points with a negative zone id (no zone, not localized) count for no zone.
  Time weights therefore come from `t` differences, never from counting points, so 3 fps
  and 10 fps sessions weigh the same.
- A *run* is a maximal sequence of consecutive points in one zone; its duration is the sum
  of its points' durations (`zone_runs`). Visits are built from runs (`visits.py`).
- Speed is measured on time bins of `SPEED_BIN_S` (floor(t / bin) per session), which averages
  out localization noise: a bin's speed is the distance between the mean positions of the
  previous and the next non-empty bins divided by the time between their mean times (one-sided
  at the ends of a session). A point is *still* when its bin's speed is below `STOP_SPEED_MPS`;
  a *still run* is a maximal sequence of still bins (`still_runs`), a stop when it lasts long
  enough (query parameter), in the zone of its first point.
- Heatmap cells at the sizes in `CELL_SIZES_M` are counted once at ingest per session and
  UTC hour (`cells`): seconds, points and entries (points whose previous point was in another cell).
- Time filters (days, hours, weekdays in the filter's time zone) apply to a visit's or a
  stop's start, and to the UTC hour bucket of points, cells and occupancy.
"""

from backend.domain.dwell import MAX_POINT_GAP_S as MAX_POINT_GAP_S  # the one dwell rule

SPEED_BIN_S = 2.0
STOP_SPEED_MPS = 0.3
# Heatmap cell sizes counted at ingest; other sizes are computed from the points.
CELL_SIZES_M = (0.5, 1.0, 2.0)
