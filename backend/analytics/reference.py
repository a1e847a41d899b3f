"""Independent pandas implementations of every metric, from the raw points.

They follow the definitions in `db.py`'s docstring step by step, without the ingest-time
tables, and serve two purposes: property tests compare the DuckDB views with them, and
`egocart bench analytics` times them as the baseline.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from backend.analytics.definitions import MAX_POINT_GAP_S, SPEED_BIN_S, STOP_SPEED_MPS
from backend.analytics.filters import AnalyticsFilters


def prepare(points: pd.DataFrame) -> pd.DataFrame:
    """Sorted points with each point's duration, binned speed, still flag and UTC hour."""
    df = points.sort_values(["session_id", "t", "frame_index"], kind="stable").reset_index(
        drop=True
    )
    df["session_id"] = df["session_id"].astype(str)
    df["source"] = df["source"].astype(str)
    g = df.groupby("session_id", sort=False)
    next_t = g["t"].shift(-1)
    df["dur_s"] = (next_t - df["t"]).clip(upper=MAX_POINT_GAP_S).fillna(0.0)
    ts = pd.to_datetime(df["ts"], utc=True).dt.tz_convert(None)
    df["ts_utc"] = ts
    df["hour_ts"] = ts.dt.floor("h")
    # Speed per time bin: mean position and time of each bin, centred difference of neighbours.
    df["_bin"] = np.floor(df["t"] / SPEED_BIN_S).astype(np.int64)
    bins = (
        df.assign(_x=df["x"].astype(np.float64), _y=df["y"].astype(np.float64))
        .groupby(["session_id", "_bin"], sort=True)
        .agg(mx=("_x", "mean"), my=("_y", "mean"), mt=("t", "mean"))
        .reset_index()
    )
    gb = bins.groupby("session_id", sort=False)
    prev = gb[["mx", "my", "mt"]].shift(1)
    nxt = gb[["mx", "my", "mt"]].shift(-1)
    # One-sided at the ends of a session: a missing neighbour is the bin itself.
    prev = prev.fillna(bins[["mx", "my", "mt"]])
    nxt = nxt.fillna(bins[["mx", "my", "mt"]])
    dt = nxt["mt"] - prev["mt"]
    bins["speed_mps"] = np.hypot(nxt["mx"] - prev["mx"], nxt["my"] - prev["my"]) / dt.where(dt != 0)
    df = df.merge(bins[["session_id", "_bin", "speed_mps"]], on=["session_id", "_bin"], how="left")
    df["still"] = (df["speed_mps"] < STOP_SPEED_MPS).fillna(False).astype(bool)
    return df.drop(columns=["_bin"])


def session_mask(df: pd.DataFrame, f: AnalyticsFilters) -> pd.Series:
    m = df["store_id"] == f.store_id
    if f.sources:
        m &= df["source"].isin(f.sources)
    if f.session_ids:
        m &= df["session_id"].isin(f.session_ids)
    return m


def time_mask(ts: pd.Series, f: AnalyticsFilters) -> pd.Series:
    """Date range (inclusive days), hours of day and ISO weekdays, in f.tz, of naive UTC times."""
    m = pd.Series(True, index=ts.index)
    if f.tz not in ("UTC", "Etc/UTC"):
        ts = ts.dt.tz_localize("UTC").dt.tz_convert(f.tz).dt.tz_localize(None)
    if f.date_from is not None:
        m &= ts >= pd.Timestamp(f.date_from)
    if f.date_to is not None:
        m &= ts < pd.Timestamp(f.date_to) + pd.Timedelta(days=1)
    if f.hours:
        m &= ts.dt.hour.isin(f.hours)
    if f.weekdays:
        m &= (ts.dt.day_of_week + 1).isin(f.weekdays)
    return m


def runs(df: pd.DataFrame, key: str = "zone_id") -> pd.DataFrame:
    """Maximal runs of equal `key` per session (df sorted by session, then time)."""
    sid = df["session_id"].to_numpy()
    val = df[key].to_numpy()
    new = np.ones(len(df), dtype=bool)
    new[1:] = (sid[1:] != sid[:-1]) | (val[1:] != val[:-1])
    rid = np.cumsum(new)
    return (
        df.groupby(rid, sort=True)
        .agg(
            session_id=("session_id", "first"),
            zone_id=("zone_id", "first"),
            value=(key, "first"),
            start_ts=("ts_utc", "first"),
            duration_s=("dur_s", "sum"),
        )
        .rename_axis("_run")
        .reset_index()
    )


def stays(df: pd.DataFrame, f: AnalyticsFilters, min_visit_s: float) -> pd.DataFrame:
    """Visits: runs of at least `min_visit_s`, neighbours in one zone merged, whole sessions,
    then kept when they start inside the filter; with the previous visit's zone and last flag."""
    r = runs(df[session_mask(df, f)])
    r = r[(r["zone_id"] >= 0) & (r["duration_s"] >= min_visit_s)]
    r = r.sort_values(["session_id", "_run"])
    new = r.groupby("session_id")["zone_id"].shift(1) != r["zone_id"]
    r = r.assign(_stay=new.astype(np.int64).groupby(r["session_id"]).cumsum())
    s = (
        r.groupby(["session_id", "_stay"], sort=True)
        .agg(
            zone_id=("zone_id", "first"),
            duration_s=("duration_s", "sum"),
            start_ts=("start_ts", "first"),
        )
        .reset_index()
    )
    g = s.groupby("session_id")["zone_id"]
    s["prev_zone"] = g.shift(1)
    s["is_first"] = s.groupby("session_id").cumcount() == 0
    s["is_last"] = g.shift(-1).isna()
    return s[time_mask(s["start_ts"], f)]


def active_sessions(df: pd.DataFrame, f: AnalyticsFilters) -> int:
    m = session_mask(df, f) & time_mask(df["hour_ts"], f)
    return int(df.loc[m, "session_id"].nunique())


def dwell(df: pd.DataFrame, f: AnalyticsFilters, min_visit_s: float = 5.0) -> pd.DataFrame:
    """Per zone: total_s, share, visits, mean, median, sessions, reach (zones with stays only)."""
    s = stays(df, f, min_visit_s)
    out = s.groupby("zone_id").agg(
        total_s=("duration_s", "sum"),
        visits=("duration_s", "size"),
        mean_visit_s=("duration_s", "mean"),
        median_visit_s=("duration_s", "median"),
        sessions=("session_id", "nunique"),
    )
    out["share_of_time"] = out["total_s"] / out["total_s"].sum()
    n = active_sessions(df, f)
    out["reach"] = out["sessions"] / n if n else 0.0
    return out


def transitions(
    df: pd.DataFrame, f: AnalyticsFilters, min_visit_s: float = 5.0
) -> tuple[dict[tuple[int, int], int], dict[int, int], dict[int, int]]:
    """(moves {(from, to): count}, entry zone counts, exit zone counts)."""
    s = stays(df, f, min_visit_s)
    pairs = s.dropna(subset=["prev_zone"])
    counted = pairs.groupby(["prev_zone", "zone_id"]).size().reset_index(name="n")
    moves = {(int(a), int(b)): int(c) for a, b, c in counted.itertuples(index=False)}
    first = s.loc[s["is_first"], "zone_id"].value_counts()
    last = s.loc[s["is_last"], "zone_id"].value_counts()
    return (
        moves,
        {int(k): int(v) for k, v in zip(first.index, first.to_numpy(), strict=True)},
        {int(k): int(v) for k, v in zip(last.index, last.to_numpy(), strict=True)},
    )


def heatmap(
    df: pd.DataFrame,
    f: AnalyticsFilters,
    *,
    cell_m: float,
    metric: str = "occupancy",
    unique_sessions: bool = False,
) -> dict[tuple[int, int], float]:
    """{(ix, iy): value} before normalization, for every cell with data."""
    d = df[session_mask(df, f)]
    ix = np.floor(d["x"].to_numpy().astype(np.float64) / cell_m).astype(np.int64)
    iy = np.floor(d["y"].to_numpy().astype(np.float64) / cell_m).astype(np.int64)
    d = d.assign(ix=ix, iy=iy)
    g = d.groupby("session_id", sort=False)
    d = d.assign(
        entry=(g["ix"].shift(1) != d["ix"]) | (g["iy"].shift(1) != d["iy"]) | g.cumcount().eq(0)
    )
    d = d[time_mask(d["hour_ts"], f)]
    cells = d.groupby(["ix", "iy"])
    if unique_sessions:
        if metric == "occupancy":
            v = cells["session_id"].nunique()
        else:
            v = d[d["entry"]].groupby(["ix", "iy"])["session_id"].nunique()
    else:
        v = cells["dur_s"].sum() if metric == "occupancy" else cells["entry"].sum()
    flat = v.reset_index(name="value")
    return {(int(a), int(b)): float(c) for a, b, c in flat.itertuples(index=False)}


def occupancy(df: pd.DataFrame, f: AnalyticsFilters) -> dict[str, pd.DataFrame]:
    """Sessions, cart-hours and zone dwell per UTC hour of day and per ISO weekday."""
    d = df[session_mask(df, f) & time_mask(df["hour_ts"], f)]
    local = d["hour_ts"]
    if f.tz not in ("UTC", "Etc/UTC"):
        local = local.dt.tz_localize("UTC").dt.tz_convert(f.tz).dt.tz_localize(None)
    d = d.assign(
        hod=local.dt.hour,
        dow=local.dt.day_of_week + 1,
        in_zone=d["dur_s"].where(d["zone_id"] >= 0, 0.0),
    )
    out = {}
    for key in ("hod", "dow"):
        out[key] = d.groupby(key).agg(
            sessions=("session_id", "nunique"),
            cart_hours=("dur_s", lambda s: s.sum() / 3600.0),
            dwell_s=("in_zone", "sum"),
        )
    out["dow_hod"] = d.groupby(["dow", "hod"])["session_id"].nunique().to_frame("sessions")
    out["zone_hod"] = d[d["zone_id"] >= 0].groupby(["zone_id", "hod"])["dur_s"].sum().to_frame()
    return out


def stops(df: pd.DataFrame, f: AnalyticsFilters, min_stop_s: float = 3.0) -> pd.DataFrame:
    """Per zone: stops, stop_s, mean, median, sessions (still runs of at least min_stop_s)."""
    r = runs(df[session_mask(df, f)], key="still")
    r = r[
        r["value"].astype(bool)
        & time_mask(r["start_ts"], f)
        & (r["duration_s"] >= min_stop_s)
        & (r["zone_id"] >= 0)
    ]
    return r.groupby("zone_id").agg(
        stops=("duration_s", "size"),
        stop_s=("duration_s", "sum"),
        mean_stop_s=("duration_s", "mean"),
        median_stop_s=("duration_s", "median"),
        sessions=("session_id", "nunique"),
    )
