"""Plotly figures of the analytics views: heatmap over the floor plan, transition matrix, Sankey."""

from __future__ import annotations

import copy
import json
import threading
from typing import Any

import numpy as np
import plotly.graph_objects as go

from backend.analytics.filters import AnalyticsFilters
from backend.analytics.schemas import HeatmapGrid, StoreGeometry, TransitionsResult

SOURCE_LABELS = {
    "localized": "localized",
    "simulated": "simulated (synthetic shoppers)",
    "ground_truth": "ground truth",
}


def source_label(filters: AnalyticsFilters) -> str:
    """Which data sources a figure shows, so simulated data is never mistaken for real."""
    sources: list[str] = list(filters.sources or SOURCE_LABELS)
    return "data: " + ", ".join(SOURCE_LABELS[s] for s in sources)


def figure_json(fig: go.Figure) -> dict[str, Any]:
    """Plain JSON (numpy arrays encoded by plotly's encoder) for the API."""
    return json.loads(fig.to_json())  # type: ignore[no-any-return]


def _store_axes(fig: go.Figure, geometry: StoreGeometry) -> None:
    fig.update_xaxes(range=[0, geometry.width_m], title="x (m)", constrain="domain")
    fig.update_yaxes(range=[0, geometry.height_m], title="y (m)", scaleanchor="x", scaleratio=1)
    if geometry.floorplan_url:
        fig.add_layout_image(
            source=geometry.floorplan_url,
            xref="x",
            yref="y",
            x=0,
            y=geometry.height_m,
            sizex=geometry.width_m,
            sizey=geometry.height_m,
            sizing="stretch",
            layer="below",
            opacity=1.0,
        )


def _zone_outlines(fig: go.Figure, geometry: StoreGeometry) -> None:
    for z in geometry.zones:
        if not z.polygon:
            continue
        xs = [p[0] for p in z.polygon] + [z.polygon[0][0]]
        ys = [p[1] for p in z.polygon] + [z.polygon[0][1]]
        fig.add_trace(
            go.Scatter(
                x=xs,
                y=ys,
                mode="lines",
                line={"color": z.color, "width": 2},
                name=z.name,
                hoverinfo="name",
                showlegend=False,
            )
        )


# The store's part of a heatmap figure (axes, floor plan image, zone outlines, template) as JSON,
# by geometry: building it through plotly's validating objects on every request was 12 % of
# the API's CPU under `egocart bench load`.
_BASE: dict[str, dict[str, Any]] = {}
_BASE_LOCK = threading.Lock()


def _store_base(geometry: StoreGeometry) -> dict[str, Any]:
    key = geometry.model_dump_json()
    with _BASE_LOCK:
        hit = _BASE.get(key)
    if hit is None:
        fig = go.Figure()
        _store_axes(fig, geometry)
        _zone_outlines(fig, geometry)
        hit = figure_json(fig)
        with _BASE_LOCK:
            if len(_BASE) >= 64:
                _BASE.clear()
            _BASE[key] = hit
    return hit


def heatmap_figure_json(grid: HeatmapGrid, geometry: StoreGeometry) -> dict[str, Any]:
    """`heatmap_figure` as plain JSON, with the store's part built once per geometry."""
    # Through a figure, so arrays get the same typed-array encoding as `heatmap_figure`'s.
    heat = json.loads(go.Figure(_heat_trace(grid)).to_json())["data"][0]
    base = copy.deepcopy(_store_base(geometry))
    base["data"] = [heat, *base.get("data", [])]
    base["layout"].update(_heat_layout(grid))
    return base


def _heat_layout(grid: HeatmapGrid) -> dict[str, Any]:
    title = f"{grid.metric.capitalize()} heatmap, {grid.cell_m:g} m cells"
    return {
        "title": {
            "text": f"{title}<br><sub>{source_label(grid.filters)}; colour capped at"
            f" p{grid.percentile:g}</sub>"
        },
        "plot_bgcolor": "white",
    }


def _heat_trace(grid: HeatmapGrid) -> go.Heatmap:
    z = np.array(grid.values, dtype=float)
    z[z <= 0] = np.nan  # empty cells stay transparent so the floor plan shows through
    xs = (np.arange(grid.nx) + 0.5) * grid.cell_m + grid.x0
    ys = (np.arange(grid.ny) + 0.5) * grid.cell_m + grid.y0
    unit = {"seconds": "s" if grid.metric == "occupancy" else "visits", "percent": "%"}.get(
        grid.normalize, "per session"
    )
    if grid.unique_sessions:
        unit = {"percent": "%", "per_session": "share of sessions"}.get(grid.normalize, "sessions")
    return go.Heatmap(
        x=xs,
        y=ys,
        z=z,
        zmin=0,
        zmax=grid.color_max or None,
        colorscale="YlOrRd",
        opacity=0.75,
        colorbar={"title": {"text": unit}},
        hovertemplate="x %{x:.1f} m, y %{y:.1f} m: %{z:.3g}<extra></extra>",
    )


def heatmap_figure(grid: HeatmapGrid, geometry: StoreGeometry) -> go.Figure:
    """The grid over the floor plan, colours capped at the robust maximum, zones outlined."""
    fig = go.Figure(_heat_trace(grid))
    _store_axes(fig, geometry)
    _zone_outlines(fig, geometry)
    fig.update_layout(**_heat_layout(grid))
    return fig


def transition_matrix_figure(tr: TransitionsResult) -> go.Figure:
    """Row probabilities as a heatmap (hover shows counts); no trace when nothing moved."""
    if not tr.transitions:
        fig = go.Figure()
        fig.update_layout(
            title={"text": f"No zone transitions<br><sub>{source_label(tr.filters)}</sub>"}
        )
        return fig
    fig = go.Figure(
        go.Heatmap(
            z=tr.probabilities,
            x=tr.zone_names,
            y=tr.zone_names,
            customdata=tr.counts,
            colorscale="Blues",
            zmin=0,
            zmax=1,
            hovertemplate="%{y} → %{x}: %{z:.0%} (%{customdata} moves)<extra></extra>",
            colorbar={"title": {"text": "P(to | from)"}},
        )
    )
    fig.update_layout(
        title={"text": f"Zone transitions<br><sub>{source_label(tr.filters)}</sub>"},
        xaxis={"title": "to"},
        yaxis={"title": "from", "autorange": "reversed"},
    )
    return fig


def sankey_figure(tr: TransitionsResult, geometry: StoreGeometry, max_links: int = 60) -> go.Figure:
    """Flows from zone to zone (left: from, right: to), the largest `max_links` moves."""
    zmap = geometry.zone_map()
    n = len(tr.zone_ids)
    index = {z: i for i, z in enumerate(tr.zone_ids)}
    colors = [zmap[z].color if z in zmap else "#999999" for z in tr.zone_ids]
    links = tr.transitions[:max_links]
    if not links:
        # an empty Sankey makes plotly.js throw (RangeError): no trace, the page shows its
        # empty state instead
        fig = go.Figure()
        fig.update_layout(
            title={"text": f"No zone-to-zone flows<br><sub>{source_label(tr.filters)}</sub>"}
        )
        return fig
    fig = go.Figure(
        go.Sankey(
            node={"label": tr.zone_names + tr.zone_names, "color": colors + colors, "pad": 8},
            link={
                "source": [index[t.from_zone] for t in links],
                "target": [n + index[t.to_zone] for t in links],
                "value": [t.count for t in links],
            },
        )
    )
    fig.update_layout(
        title={"text": f"Zone-to-zone flows<br><sub>{source_label(tr.filters)}</sub>"}
    )
    return fig
