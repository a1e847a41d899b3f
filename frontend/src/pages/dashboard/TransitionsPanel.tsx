import { api, load } from "../../api/client";
import { ExportLinks } from "../../components/ExportLinks";
import { Plot, shortLabels } from "../../components/Plot";
import { Empty, ErrorBox, Loading, Panel } from "../../components/ui";
import { useLoad } from "../../stores";
import { NoMatch, setParam, type PanelProps } from "./common";

export function TransitionsPanel(props: PanelProps) {
  const kind = props.query.get("flow") === "sankey" ? "sankey" : "matrix";
  const q = { ...props.af, min_visit_s: props.minVisit };
  const [fig, retry] = useLoad(
    () => load(() => api.GET("/api/analytics/transitions/figure", { params: { query: { ...q, kind } } })),
    [props.fkey, kind],
  );
  // a figure without traces (nothing moved) is an empty state, never a plotly error
  const traces = fig.state === "ok" ? fig.data.data.filter((t) => t.type !== "sankey" || ((t.link as { value?: unknown[] })?.value?.length ?? 0) > 0) : [];
  return (
    <Panel
      title="Flows between zones"
      id="transitions-panel"
      actions={
        <>
          <div class="segmented" role="group" aria-label="Flow view">
            {(["matrix", "sankey"] as const).map((k) => (
              <button key={k} type="button" aria-pressed={kind === k} onClick={() => setParam(props.query, "flow", k === "matrix" ? null : k)}>
                {k === "matrix" ? "Matrix" : "Sankey"}
              </button>
            ))}
          </div>
          {props.exports && <ExportLinks dataset="transitions" query={q} label="transitions" />}
        </>
      }
    >
      {fig.state === "loading" && <Loading what="flows" />}
      {fig.state === "error" && <ErrorBox message={fig.message} retry={retry} />}
      {fig.state === "missing" && <Empty>Flow analytics are not available on this server.</Empty>}
      {fig.state === "ok" &&
        (traces.length ? (
          <Plot figure={shortLabels({ ...fig.data, data: traces })} label={`Zone-to-zone flows as a ${kind}`} height={520} testId="transitions-chart" server />
        ) : (
          <NoMatch filters={props.filters}>No cart moved from one zone to another in this selection.</NoMatch>
        ))}
    </Panel>
  );
}
