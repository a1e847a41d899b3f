import { api, load } from "../../api/client";
import { ExportLinks, type Exportable } from "../../components/ExportLinks";
import { Panel } from "../../components/ui";
import { useLoad } from "../../stores";
import type { PanelProps } from "./common";
import type { Metric, Normalize } from "./HeatmapPanel";

export function ExportsPanel(props: PanelProps & { metric: Metric; normalize: Normalize }) {
  const q = { ...props.af, min_visit_s: props.minVisit };
  const rows: [string, Exportable, string, object][] = [
    ["Trajectory points", "trajectories", "every localized point of the matching sessions (t_s, x_m, y_m, …)", q],
    ["Zone visits", "visits", "one row per visit: session, zone, entry, exit, duration_s", q],
    ["Dwell per zone", "dwell", "the dwell table above (total_s, share_of_time_pct, …)", q],
    ["Transitions", "transitions", "zone-to-zone counts and probability_pct", q],
    ["Heatmap cells", "heatmap", "the heatmap grid as shown, one row per cell", { ...q, metric: props.metric, normalize: props.normalize }],
  ];
  // the two large datasets are sized before anyone starts them (rows counted, bytes measured)
  const est = (dataset: "trajectories" | "visits") => () =>
    load(() =>
      api.GET("/api/analytics/export/{dataset}/estimate", { params: { path: { dataset }, query: q } }),
    );
  const [traj] = useLoad(est("trajectories"), [props.fkey]);
  const [vis] = useLoad(est("visits"), [props.fkey]);
  const size = (e: typeof traj) =>
    e.state === "ok"
      ? ` · ${e.data.rows.toLocaleString()} rows, about ${bytes(e.data.csv_bytes)} as CSV${e.data.csv_bytes > 50e6 ? " (large: it streams, so it starts at once; Parquet is several times smaller)" : ""}`
      : "";
  const sized: Partial<Record<Exportable, string>> = { trajectories: size(traj), visits: size(vis) };
  return (
    <Panel title="Exports with the current filters" id="exports-panel" wide>
      <p class="muted small">
        Numbers are rounded (seconds to 0.1 s, metres to 1 cm, shares in % to 0.1) with the unit in each column name; Parquet keeps full precision.
      </p>
      <div class="table-wrap">
        <table>
          <tbody>
            {rows.map(([name, ds, what, query]) => (
              <tr key={ds}>
                <th scope="row">{name}</th>
                <td class="muted" data-testid={`export-about-${ds}`}>
                  {what}
                  {sized[ds] ?? ""}
                </td>
                <td class="num">
                  <ExportLinks dataset={ds} query={query} label={name.toLowerCase()} />
                </td>
              </tr>
            ))}
          </tbody>
        </table>
      </div>
    </Panel>
  );
}

function bytes(n: number): string {
  if (n >= 1e9) return `${(n / 1e9).toFixed(1)} GB`;
  if (n >= 1e6) return `${(n / 1e6).toFixed(n >= 1e8 ? 0 : 1)} MB`;
  return `${Math.max(1, Math.round(n / 1e3))} kB`;
}
