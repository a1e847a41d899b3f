import { ExportLinks, type Exportable } from "../../components/ExportLinks";
import { Panel } from "../../components/ui";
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
                <td class="muted">{what}</td>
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
