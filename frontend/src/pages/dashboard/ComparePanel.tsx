// Period B against period A: by default the last 7 days with data against the 7 before
// (the server picks them); a date picked here goes into the URL with its partner dates.
import { useMemo } from "preact/hooks";
import { api, load, type PlotlyFigure } from "../../api/client";
import { ExportLinks } from "../../components/ExportLinks";
import { Plot } from "../../components/Plot";
import { OKABE_ITO } from "../../components/colors";
import { Empty, ErrorBox, Loading, Panel, fmtDuration } from "../../components/ui";
import { navigate } from "../../router";
import { useLoad } from "../../stores";
import { NoMatch, type PanelProps } from "./common";

type Periods = { a_from: string; a_to: string; b_from: string; b_to: string };
const KEYS = ["a_from", "a_to", "b_from", "b_to"] as const;
const DATE = /^\d{4}-\d{2}-\d{2}$/;

export function ComparePanel(props: PanelProps) {
  const { query } = props;
  const asked = KEYS.map((k) => query.get(k) ?? "");
  const picked: Periods | null = asked.every((d) => DATE.test(d)) ? { a_from: asked[0], a_to: asked[1], b_from: asked[2], b_to: asked[3] } : null;
  const q = { ...props.af, min_visit_s: props.minVisit, ...(picked ?? {}) };
  const [cmp, retry] = useLoad(() => load(() => api.GET("/api/analytics/compare", { params: { query: q } })), [props.fkey, JSON.stringify(picked)]);
  const c = cmp.state === "ok" ? cmp.data : null;
  const shown: Periods | null = picked ?? (c && c.a.date_from && c.a.date_to && c.b.date_from && c.b.date_to ? { a_from: c.a.date_from, a_to: c.a.date_to, b_from: c.b.date_from, b_to: c.b.date_to } : null);
  const set = (k: (typeof KEYS)[number], v: string) => {
    if (!shown || !DATE.test(v)) return;
    const p = { ...shown, [k]: v };
    // a period never ends before it starts: moving one end drags the other along
    if (k === "a_from" && p.a_to < v) p.a_to = v;
    if (k === "a_to" && p.a_from > v) p.a_from = v;
    if (k === "b_from" && p.b_to < v) p.b_to = v;
    if (k === "b_to" && p.b_from > v) p.b_from = v;
    const nq = new URLSearchParams(query);
    for (const kk of KEYS) nq.set(kk, p[kk]);
    navigate(`/dashboard?${nq}`, true);
  };
  const fig = useMemo<PlotlyFigure | null>(() => {
    if (!c || !c.zones.some((z) => z.a.total_s || z.b.total_s)) return null;
    const zs = c.zones.slice().sort((x, y) => Math.abs(y.share_diff) - Math.abs(x.share_diff));
    return {
      data: [
        { type: "bar", name: "Period A", y: zs.map((z) => z.zone_name), x: zs.map((z) => z.a.share_of_time * 100), orientation: "h", marker: { color: OKABE_ITO[4] }, hovertemplate: "%{y}: %{x:.1f} %<extra>A</extra>" },
        { type: "bar", name: "Period B", y: zs.map((z) => z.zone_name), x: zs.map((z) => z.b.share_of_time * 100), orientation: "h", marker: { color: OKABE_ITO[1] }, hovertemplate: "%{y}: %{x:.1f} %<extra>B</extra>" },
      ],
      layout: { barmode: "group", xaxis: { title: { text: "% of time in zones" } }, yaxis: { automargin: true, autorange: "reversed" }, legend: { orientation: "h", y: 1.08 }, margin: { l: 120, r: 16, t: 24, b: 40 } },
    };
  }, [c]);
  const input = (k: (typeof KEYS)[number], label: string, min?: string, max?: string) => (
    <input type="date" aria-label={label} value={shown?.[k] ?? ""} min={min} max={max} onChange={(e) => set(k, e.currentTarget.value)} data-testid={`compare-${k}`} />
  );
  return (
    <Panel title="Compare two periods" id="compare-panel" wide actions={props.exports && shown && <ExportLinks dataset="compare" query={{ ...q, ...shown }} label="the period comparison" />}>
      <div class="form-row">
        <fieldset class="period">
          <legend>Period A</legend>
          {input("a_from", "Period A from", undefined, shown?.a_to)}
          <span aria-hidden="true">–</span>
          {input("a_to", "Period A to", shown?.a_from)}
        </fieldset>
        <fieldset class="period">
          <legend>Period B</legend>
          {input("b_from", "Period B from", undefined, shown?.b_to)}
          <span aria-hidden="true">–</span>
          {input("b_to", "Period B to", shown?.b_from)}
        </fieldset>
        {!picked && <p class="muted small">The last 7 days with data against the 7 days before.</p>}
      </div>
      {cmp.state === "loading" && <Loading what="the comparison" />}
      {cmp.state === "error" && <ErrorBox message={cmp.message} retry={retry} />}
      {cmp.state === "missing" && <Empty>Period comparison is not available on this server.</Empty>}
      {c && (
        <>
          <div class="cards" data-testid="compare-cards">
            {(["a", "b"] as const).map((k) => (
              <div class="card" key={k}>
                <h3>Period {k.toUpperCase()}</h3>
                <p class="big">{c[k].sessions} sessions</p>
                <p class="muted small">
                  {c[k].date_from} – {c[k].date_to} · mean visit {fmtDuration(c[k].mean_session_s)} · {c[k].transitions} zone changes
                </p>
              </div>
            ))}
          </div>
          {fig ? (
            <Plot figure={fig} label="Share of time per zone in period A and period B" height={Math.max(240, c.zones.length * 30 + 80)} testId="compare-chart" />
          ) : (
            <NoMatch filters={props.filters} sessions={c.a.sessions + c.b.sessions}>
              No zone time in either period.
            </NoMatch>
          )}
        </>
      )}
    </Panel>
  );
}
