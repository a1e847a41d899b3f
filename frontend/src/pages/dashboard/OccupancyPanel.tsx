import { useMemo } from "preact/hooks";
import { api, load, type OccupancyResult, type PlotlyFigure } from "../../api/client";
import { ExportLinks } from "../../components/ExportLinks";
import { Plot } from "../../components/Plot";
import { OKABE_ITO, VIRIDIS_PLOTLY } from "../../components/colors";
import { Empty, ErrorBox, Loading, Panel } from "../../components/ui";
import { WEEKDAYS } from "../../filters";
import { useLoad } from "../../stores";
import { NoMatch, type PanelProps } from "./common";

export function OccupancyPanel(props: PanelProps) {
  const [occ, retry] = useLoad(() => load(() => api.GET("/api/analytics/occupancy", { params: { query: props.af } })), [props.fkey]);
  const o: OccupancyResult | null = occ.state === "ok" ? occ.data : null;
  const any = !!o && o.by_hour.some((r) => r.sessions);
  const hourFig = useMemo<PlotlyFigure | null>(
    () =>
      o && {
        data: [{ type: "bar", x: o.by_hour.map((r) => r.key), y: o.by_hour.map((r) => r.sessions), marker: { color: OKABE_ITO[0] }, hovertemplate: "%{x}:00 — %{y} sessions<extra></extra>" }],
        layout: { xaxis: { title: { text: "hour of day (UTC)" }, dtick: 2 }, yaxis: { title: { text: "sessions" } } },
      },
    [o],
  );
  const gridFig = useMemo<PlotlyFigure | null>(
    () =>
      o && {
        data: [{ type: "heatmap", z: o.weekday_hour_sessions, x: Array.from({ length: 24 }, (_, h) => h), y: WEEKDAYS, colorscale: VIRIDIS_PLOTLY, hovertemplate: "%{y} %{x}:00 — %{z} sessions<extra></extra>", colorbar: { title: { text: "sessions" } } }],
        layout: { xaxis: { title: { text: "hour of day (UTC)" }, dtick: 2 }, yaxis: { autorange: "reversed" }, margin: { l: 48, r: 16, t: 8, b: 40 } },
      },
    [o],
  );
  return (
    <Panel title="Busy hours and weekdays" id="occupancy-panel" actions={props.exports && <ExportLinks dataset="occupancy" query={props.af} label="occupancy by hour and weekday" />}>
      {occ.state === "loading" && <Loading what="occupancy" />}
      {occ.state === "error" && <ErrorBox message={occ.message} retry={retry} />}
      {occ.state === "missing" && <Empty>Occupancy analytics are not available on this server.</Empty>}
      {o && !any && <NoMatch filters={props.filters} sessions={0} />}
      {any && hourFig && gridFig && (
        <>
          <Plot figure={hourFig} label="Sessions by hour of day" height={220} testId="occupancy-hour" />
          <Plot figure={gridFig} label="Sessions by weekday and hour" height={260} />
        </>
      )}
    </Panel>
  );
}
