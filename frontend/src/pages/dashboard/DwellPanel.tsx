import { useMemo } from "preact/hooks";
import { api, load, type DwellResult, type PlotlyFigure } from "../../api/client";
import { ExportLinks } from "../../components/ExportLinks";
import { Plot } from "../../components/Plot";
import { OKABE_ITO } from "../../components/colors";
import { Empty, ErrorBox, Loading, Panel, fmtDuration, fmtPct } from "../../components/ui";
import { useLoad } from "../../stores";
import { NoMatch, type PanelProps } from "./common";

function byDepartment(d: DwellResult) {
  const m = new Map<string, number>();
  for (const z of d.zones) m.set(z.department, (m.get(z.department) ?? 0) + z.total_s);
  return [...m.entries()].map(([department, total_s]) => ({ department, total_s })).filter((x) => x.total_s > 0).sort((a, b) => b.total_s - a.total_s);
}

export function DwellPanel(props: PanelProps) {
  const q = { ...props.af, min_visit_s: props.minVisit };
  const [dwell, retry] = useLoad(() => load(() => api.GET("/api/analytics/dwell", { params: { query: q } })), [props.fkey]);
  const depts = useMemo(() => (dwell.state === "ok" ? byDepartment(dwell.data) : []), [dwell]);
  const fig: PlotlyFigure | null = depts.length
    ? {
        data: [
          {
            type: "bar",
            orientation: "h",
            y: depts.map((d) => d.department),
            x: depts.map((d) => d.total_s / 60),
            marker: { color: OKABE_ITO[0] },
            hovertemplate: "%{y}: %{x:.1f} min<extra></extra>",
          },
        ],
        layout: { xaxis: { title: { text: "minutes" } }, yaxis: { automargin: true, autorange: "reversed" }, margin: { l: 120, r: 16, t: 8, b: 40 } },
      }
    : null;
  return (
    <Panel title="Dwell per department" id="dwell-panel" actions={props.exports && <ExportLinks dataset="dwell" query={q} label="dwell per zone" />}>
      {dwell.state === "loading" && <Loading what="dwell" />}
      {dwell.state === "error" && <ErrorBox message={dwell.message} retry={retry} />}
      {dwell.state === "missing" && <Empty>Dwell analytics are not available on this server.</Empty>}
      {dwell.state === "ok" && !depts.length && (
        <NoMatch filters={props.filters} sessions={dwell.data.sessions}>
          No stay of {props.minVisit} s or more in a zone: lower “Count a visit after”.
        </NoMatch>
      )}
      {fig && <Plot figure={fig} label={`Dwell per department: ${depts.map((d) => `${d.department} ${(d.total_s / 60).toFixed(0)} min`).join(", ")}`} height={Math.max(200, depts.length * 26 + 60)} testId="dwell-chart" />}
      {dwell.state === "ok" && depts.length > 0 && (
        <details>
          <summary>Table per zone ({dwell.data.sessions} sessions)</summary>
          <div class="table-wrap">
            <table data-testid="dwell-table">
              <thead>
                <tr>
                  <th scope="col">Zone</th>
                  <th scope="col" class="num">Time</th>
                  <th scope="col" class="num">Share</th>
                  <th scope="col" class="num">Visits</th>
                  <th scope="col" class="num">Median visit</th>
                  <th scope="col" class="num">Reach</th>
                </tr>
              </thead>
              <tbody>
                {dwell.data.zones.map((z) => (
                  <tr key={z.zone_id}>
                    <td>
                      <span class="swatch" style={{ background: z.color }} /> {z.zone_name}
                    </td>
                    <td class="num">{fmtDuration(z.total_s)}</td>
                    <td class="num">{fmtPct(z.share_of_time)}</td>
                    <td class="num">{z.visits}</td>
                    <td class="num">{fmtDuration(z.median_visit_s)}</td>
                    <td class="num">{fmtPct(z.reach)}</td>
                  </tr>
                ))}
              </tbody>
            </table>
          </div>
        </details>
      )}
    </Panel>
  );
}
