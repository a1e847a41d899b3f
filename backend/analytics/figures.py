"""Plotly figures of the analytics views: heatmap over the floor plan, transition matrix, Sankey."""

from __future__ import annotations

import json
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


def heatmap_figure(grid: HeatmapGrid, geometry: StoreGeometry) -> go.Figure:
    """The grid over the floor plan, colours capped at the robust maximum, zones outlined."""
    z = np.array(grid.values, dtype=float)
    z[z <= 0] = np.nan  # empty cells stay transparent so the floor plan shows through
    xs = (np.arange(grid.nx) + 0.5) * grid.cell_m + grid.x0
    ys = (np.arange(grid.ny) + 0.5) * grid.cell_m + grid.y0
    unit = {"seconds": "s" if grid.metric == "occupancy" else "visits", "percent": "%"}.get(
        grid.normalize, "per session"
    )
    if grid.unique_sessions:
        unit = {"percent": "%", "per_session": "share of sessions"}.get(grid.normalize, "sessions")
    fig = go.Figure(
        go.Heatmap(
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
    )
    _store_axes(fig, geometry)
    _zone_outlines(fig, geometry)
    title = f"{grid.metric.capitalize()} heatmap, {grid.cell_m:g} m cells"
    fig.update_layout(
        title={
            "text": f"{title}<br><sub>{source_label(grid.filters)}; colour capped at"
            f" p{grid.percentile:g}</sub>"
        },
        plot_bgcolor="white",
    )
    return fig


def transition_matrix_figure(tr: TransitionsResult) -> go.Figure:
    """Row probabilities as a heatmap (hover shows counts)."""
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
