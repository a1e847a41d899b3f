import { useEffect, useMemo, useState } from "preact/hooks";
import { api, load, type DwellResult, type HeatmapGrid, type OccupancyResult, type PlotlyFigure, type Store } from "../api/client";
import { can, useAuth } from "../auth";
import { SOURCES, WEEKDAYS, apiFilters, readFilters, writeFilters, type Filters, type Source } from "../filters";
import { navigate, useLocation } from "../router";
import { useLoad, useStores } from "../stores";
import { FloorPlan } from "../components/FloorPlan";
import { ClientCsv, ExportLinks } from "../components/ExportLinks";
import { Plot, shortLabels } from "../components/Plot";
import { OKABE_ITO, VIRIDIS_CSS, VIRIDIS_PLOTLY } from "../components/colors";
import { Empty, ErrorBox, Loading, Panel, fmtDuration, fmtNum, fmtPct } from "../components/ui";

type Metric = "occupancy" | "visits";
const MIN_VISITS = [0, 2, 5, 10, 30, 60];
type Normalize = "seconds" | "per_session" | "percent";

export function DashboardPage() {
  const stores = useStores();
  const loc = useLocation();
  if (stores.state === "loading") return <Loading what="stores" />;
  if (stores.state === "error") return <ErrorBox message={stores.message} />;
  if (stores.state === "missing" || !stores.data.length) return <Empty>No store is set up yet.</Empty>;
  const filters = readFilters(loc.query, stores.data[0].id);
  const store = stores.data.find((s) => s.id === filters.store_id);
  if (!store) return <ErrorBox message={`There is no store “${filters.store_id}”.`} />;
  return <Dashboard store={store} stores={stores.data} filters={filters} query={loc.query} />;
}

function setFilters(f: Filters, query: URLSearchParams) {
  navigate(`/dashboard?${writeFilters(f, query)}`, true);
}

function setParam(query: URLSearchParams, k: string, v: string | null) {
  const q = new URLSearchParams(query);
  if (v) q.set(k, v);
  else q.delete(k);
  navigate(`/dashboard?${q}`, true);
}

function Dashboard(props: { store: Store; stores: Store[]; filters: Filters; query: URLSearchParams }) {
  const { store, filters, query } = props;
  const auth = useAuth();
  const exports = can(auth, "export");
  const af = useMemo(() => apiFilters(filters), [JSON.stringify(filters)]);
  const key = JSON.stringify(af);
  const mvRaw = query.get("min_visit_s");
  const minVisit = mvRaw !== null && MIN_VISITS.includes(Number(mvRaw)) ? Number(mvRaw) : 5;
  // dwell, flows and comparisons ignore pass-throughs shorter than this
  const afv = useMemo(() => ({ ...af, min_visit_s: minVisit }), [key, minVisit]);
  const vkey = `${key}|${minVisit}`;
  const metric = (query.get("metric") as Metric) || "occupancy";
  const normalize = (query.get("normalize") as Normalize) || "seconds";

  return (
    <div class="page">
      <h1>{store.name}: store dashboard</h1>
      <FilterBar {...props} minVisit={minVisit} />
      <div class="dash-grid">
        <HeatmapPanel store={store} af={af} fkey={key} metric={metric} normalize={normalize} query={query} exports={exports} />
        <DwellPanel af={afv} fkey={vkey} exports={exports} />
        <TransitionsPanel af={afv} fkey={vkey} exports={exports} kind={query.get("flow") === "sankey" ? "sankey" : "matrix"} query={query} />
        <OccupancyPanel af={af} fkey={key} exports={exports} />
        <StopsPanel af={af} fkey={key} exports={exports} />
        <ComparePanel af={afv} fkey={vkey} query={query} exports={exports} />
        {exports && <ExportsPanel af={afv} metric={metric} normalize={normalize} />}
      </div>
    </div>
  );
}

function FilterBar({ stores, filters, query, minVisit }: { stores: Store[]; filters: Filters; query: URLSearchParams; minVisit: number }) {
  const update = (p: Partial<Filters>) => setFilters({ ...filters, ...p }, query);
  const toggle = <T,>(xs: T[], x: T) => (xs.includes(x) ? xs.filter((y) => y !== x) : [...xs, x]);
  const hours = Array.from({ length: 24 }, (_, h) => h);
  return (
    <form class="filters" aria-label="Dashboard filters" onSubmit={(e) => e.preventDefault()} data-testid="filters">
      <label>
        Store
        <select value={filters.store_id} onChange={(e) => update({ store_id: e.currentTarget.value })}>
          {stores.map((s) => (
            <option key={s.id} value={s.id}>
              {s.name}
            </option>
          ))}
        </select>
      </label>
      <label>
        From
        <input type="date" value={filters.date_from ?? ""} onChange={(e) => update({ date_from: e.currentTarget.value || null })} data-testid="date-from" />
      </label>
      <label>
        To
        <input type="date" value={filters.date_to ?? ""} onChange={(e) => update({ date_to: e.currentTarget.value || null })} data-testid="date-to" />
      </label>
      <label>
        Hours (UTC)
        <span class="pair">
          <select
            aria-label="First hour"
            value={filters.hour_from ?? ""}
            data-testid="hour-from"
            onChange={(e) => {
              const v = e.currentTarget.value;
              update(v === "" ? { hour_from: null, hour_to: null } : { hour_from: Number(v), hour_to: filters.hour_to ?? 23 });
            }}
          >
            <option value="">all day</option>
            {hours.map((h) => (
              <option key={h} value={h}>
                {String(h).padStart(2, "0")}:00
              </option>
            ))}
          </select>
          <span aria-hidden="true">–</span>
          <select
            aria-label="Last hour"
            value={filters.hour_to ?? ""}
            data-testid="hour-to"
            onChange={(e) => {
              const v = e.currentTarget.value;
              update(v === "" ? { hour_from: null, hour_to: null } : { hour_to: Number(v), hour_from: filters.hour_from ?? 0 });
            }}
          >
            <option value="">all day</option>
            {hours.map((h) => (
              <option key={h} value={h}>
                {String(h).padStart(2, "0")}:59
              </option>
            ))}
          </select>
        </span>
      </label>
      <fieldset>
        <legend>Weekdays</legend>
        {WEEKDAYS.map((w, i) => (
          <label key={w} class="check">
            <input type="checkbox" checked={filters.weekdays.includes(i + 1)} onChange={() => update({ weekdays: toggle(filters.weekdays, i + 1).sort() })} />
            {w}
          </label>
        ))}
      </fieldset>
      <fieldset>
        <legend>Source</legend>
        {SOURCES.map((s) => (
          <label key={s} class="check">
            <input type="checkbox" checked={filters.sources.includes(s)} onChange={() => update({ sources: toggle<Source>(filters.sources, s) })} data-testid={`source-${s}`} />
            {s.replace("_", " ")}
          </label>
        ))}
      </fieldset>
      <label>
        Count a visit after
        <select
          value={String(minVisit)}
          onChange={(e) => setParam(query, "min_visit_s", e.currentTarget.value === "5" ? null : e.currentTarget.value)}
          title="Shorter stays in a zone are pass-throughs: they count for the heatmap, not for dwell, visits or flows"
        >
          {MIN_VISITS.map((s) => (
            <option key={s} value={s}>
              {s} s
            </option>
          ))}
        </select>
      </label>
      <button type="button" class="link-button" onClick={() => navigate(`/dashboard?store_id=${encodeURIComponent(filters.store_id)}`, true)}>
        Clear filters
      </button>
    </form>
  );
}

const NORMALIZE_WORDS: Record<Normalize, string> = {
  seconds: "seconds",
  per_session: "per session",
  percent: "% of total",
};

function HeatmapPanel(props: { store: Store; af: object; fkey: string; metric: Metric; normalize: Normalize; query: URLSearchParams; exports: boolean }) {
  const { store, metric, normalize, query } = props;
  const [grid, retry, busy] = useLoad(
    () =>
      load(() =>
        api.GET("/api/analytics/heatmap", {
          params: { query: { ...(props.af as { store_id: string }), metric, normalize, format: "grid" } },
        }),
      ),
    [props.fkey, metric, normalize],
  );
  // format=grid always answers a HeatmapGrid (the union covers format=figure)
  const g = grid.state === "ok" && "values" in grid.data ? (grid.data as HeatmapGrid) : null;
  const unit = metric === "visits" ? (normalize === "percent" ? "% of visits" : normalize === "per_session" ? "visits per session" : "visits") : normalize === "percent" ? "% of time" : normalize === "per_session" ? "s per session" : "seconds";
  return (
    <Panel
      title="Where carts spend time"
      id="heatmap-panel"
      wide
      actions={
        <>
          <div class="segmented" role="group" aria-label="Heatmap metric">
            {(["occupancy", "visits"] as Metric[]).map((m) => (
              <button key={m} type="button" aria-pressed={metric === m} onClick={() => setParam(query, "metric", m === "occupancy" ? null : m)}>
                {m === "occupancy" ? "Time" : "Visits"}
              </button>
            ))}
          </div>
          <label class="inline">
            Scale
            <select value={normalize} onChange={(e) => setParam(query, "normalize", e.currentTarget.value === "seconds" ? null : e.currentTarget.value)} data-testid="heatmap-normalize">
              {(Object.keys(NORMALIZE_WORDS) as Normalize[]).map((n) => (
                <option key={n} value={n}>
                  {n === "seconds" ? (metric === "visits" ? "count" : "seconds") : NORMALIZE_WORDS[n]}
                </option>
              ))}
            </select>
          </label>
          {props.exports && (
            <ExportLinks dataset="heatmap" query={{ ...props.af, metric, normalize }} label="the heatmap" />
          )}
        </>
      }
    >
      {grid.state === "loading" && <Loading what="the heatmap" />}
      {grid.state === "error" && <ErrorBox message={grid.message} retry={retry} />}
      {grid.state === "missing" && <Empty>Heatmaps are not available on this server.</Empty>}
      {g && (
        <div class="heatmap" aria-busy={busy} data-testid="heatmap" data-sessions={g.sessions} data-total={g.total.toFixed(3)} data-busy={busy ? "1" : "0"}>
          {g.sessions === 0 && <Empty>No session matches these filters.</Empty>}
          <FloorPlan
            store={store}
            heatmap={g.sessions ? g : null}
            zoneOpacity={0.06}
            label={`Heatmap of ${metric === "visits" ? "visits" : "time"} over the floor plan of ${store.name}, ${g.sessions} sessions`}
          />
          <div class="colorbar">
            <span>0</span>
            <span class="ramp" style={{ background: VIRIDIS_CSS }} aria-hidden="true" />
            <span>
              ≥ {fmtNum(g.color_max, g.color_max < 10 ? 2 : 0)} {unit} per {g.cell_m} m cell
            </span>
          </div>
          <p class="muted small">
            {g.sessions} sessions · colour ∝ square root, capped at the {g.percentile}th percentile so one busy cell does not wash out the rest.
          </p>
        </div>
      )}
    </Panel>
  );
}

function DwellPanel(props: { af: object; fkey: string; exports: boolean }) {
  const [dwell, retry] = useLoad(
    () => load(() => api.GET("/api/analytics/dwell", { params: { query: props.af as { store_id: string } } })),
    [props.fkey],
  );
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
    <Panel title="Dwell per department" id="dwell-panel" actions={props.exports && <ExportLinks dataset="dwell" query={props.af as Record<string, unknown>} label="dwell per zone" />}>
      {dwell.state === "loading" && <Loading what="dwell" />}
      {dwell.state === "error" && <ErrorBox message={dwell.message} retry={retry} />}
      {dwell.state === "missing" && <Empty>Dwell analytics are not available on this server.</Empty>}
      {dwell.state === "ok" && !depts.length && <Empty>No dwell in this selection.</Empty>}
      {fig && <Plot figure={fig} label={`Dwell per department: ${depts.map((d) => `${d.department} ${(d.total_s / 60).toFixed(0)} min`).join(", ")}`} height={Math.max(200, depts.length * 26 + 60)} testId="dwell-chart" />}
      {dwell.state === "ok" && dwell.data.zones.length > 0 && (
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

function byDepartment(d: DwellResult) {
  const m = new Map<string, number>();
  for (const z of d.zones) m.set(z.department, (m.get(z.department) ?? 0) + z.total_s);
  return [...m.entries()].map(([department, total_s]) => ({ department, total_s })).filter((x) => x.total_s > 0).sort((a, b) => b.total_s - a.total_s);
}

function TransitionsPanel(props: { af: object; fkey: string; exports: boolean; kind: "matrix" | "sankey"; query: URLSearchParams }) {
  const [fig, retry] = useLoad(
    () =>
      load(() =>
        api.GET("/api/analytics/transitions/figure", { params: { query: { ...(props.af as { store_id: string }), kind: props.kind } } }),
      ),
    [props.fkey, props.kind],
  );
  return (
    <Panel
      title="Flows between zones"
      id="transitions-panel"
      actions={
        <>
          <div class="segmented" role="group" aria-label="Flow view">
            {(["matrix", "sankey"] as const).map((k) => (
              <button key={k} type="button" aria-pressed={props.kind === k} onClick={() => setParam(props.query, "flow", k === "matrix" ? null : k)}>
                {k === "matrix" ? "Matrix" : "Sankey"}
              </button>
            ))}
          </div>
          {props.exports && <ExportLinks dataset="transitions" query={props.af as Record<string, unknown>} label="transitions" />}
        </>
      }
    >
      {fig.state === "loading" && <Loading what="flows" />}
      {fig.state === "error" && <ErrorBox message={fig.message} retry={retry} />}
      {fig.state === "missing" && <Empty>Flow analytics are not available on this server.</Empty>}
      {fig.state === "ok" && (fig.data.data.length ? <Plot figure={shortLabels(fig.data)} label={`Zone-to-zone flows as a ${props.kind}`} height={520} testId="transitions-chart" server /> : <Empty>No movement between zones in this selection.</Empty>)}
    </Panel>
  );
}

function OccupancyPanel(props: { af: object; fkey: string; exports: boolean }) {
  const [occ, retry] = useLoad(
    () => load(() => api.GET("/api/analytics/occupancy", { params: { query: props.af as { store_id: string } } })),
    [props.fkey],
  );
  const o: OccupancyResult | null = occ.state === "ok" ? occ.data : null;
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
    <Panel
      title="Busy hours and weekdays"
      id="occupancy-panel"
      actions={
        props.exports &&
        o && (
          <ClientCsv
            label="occupancy by weekday and hour"
            filename="occupancy.csv"
            header={["weekday", "hour", "sessions"]}
            rows={o.weekday_hour_sessions.flatMap((row, d) => row.map((n, h) => [d + 1, h, n]))}
          />
        )
      }
    >
      {occ.state === "loading" && <Loading what="occupancy" />}
      {occ.state === "error" && <ErrorBox message={occ.message} retry={retry} />}
      {occ.state === "missing" && <Empty>Occupancy analytics are not available on this server.</Empty>}
      {o && !o.by_hour.some((r) => r.sessions) && <Empty>No session in this selection.</Empty>}
      {o && o.by_hour.some((r) => r.sessions) && hourFig && gridFig && (
        <>
          <Plot figure={hourFig} label="Sessions by hour of day" height={220} testId="occupancy-hour" />
          <Plot figure={gridFig} label="Sessions by weekday and hour" height={260} />
        </>
      )}
    </Panel>
  );
}

function StopsPanel(props: { af: object; fkey: string; exports: boolean }) {
  const [stops, retry] = useLoad(
    () => load(() => api.GET("/api/analytics/stops", { params: { query: props.af as { store_id: string } } })),
    [props.fkey],
  );
  const rows = stops.state === "ok" ? stops.data.zones.filter((z) => z.stops > 0).sort((a, b) => b.stop_s - a.stop_s) : [];
  return (
    <Panel
      title="Where carts stand still"
      id="stops-panel"
      actions={
        props.exports &&
        rows.length > 0 && (
          <ClientCsv
            label="stops per zone"
            filename="stops.csv"
            header={["zone_id", "zone", "stops", "stop_s", "median_stop_s", "still_share", "sessions"]}
            rows={rows.map((z) => [z.zone_id, z.zone_name, z.stops, z.stop_s, z.median_stop_s, z.still_share, z.sessions])}
          />
        )
      }
    >
      {stops.state === "loading" && <Loading what="stops" />}
      {stops.state === "error" && <ErrorBox message={stops.message} retry={retry} />}
      {stops.state === "missing" && <Empty>Stop analytics are not available on this server.</Empty>}
      {stops.state === "ok" && !rows.length && <Empty>No cart stood still in this selection.</Empty>}
      {rows.length > 0 && stops.state === "ok" && (
        <>
          <p class="muted small">
            {stops.data.total_stops} stops of at least {stops.data.min_stop_s} s below {stops.data.stop_speed_mps} m/s.
          </p>
          <div class="table-wrap">
            <table data-testid="stops-table">
              <thead>
                <tr>
                  <th scope="col">Zone</th>
                  <th scope="col" class="num">Stops</th>
                  <th scope="col" class="num">Time still</th>
                  <th scope="col" class="num">Median stop</th>
                  <th scope="col" class="num">Share of zone time</th>
                </tr>
              </thead>
              <tbody>
                {rows.slice(0, 10).map((z) => (
                  <tr key={z.zone_id}>
                    <td>{z.zone_name}</td>
                    <td class="num">{z.stops}</td>
                    <td class="num">{fmtDuration(z.stop_s)}</td>
                    <td class="num">{fmtDuration(z.median_stop_s)}</td>
                    <td class="num">{fmtPct(z.still_share)}</td>
                  </tr>
                ))}
              </tbody>
            </table>
          </div>
        </>
      )}
    </Panel>
  );
}

function ComparePanel(props: { af: object; fkey: string; query: URLSearchParams; exports: boolean }) {
  const { query } = props;
  const a_from = query.get("a_from") ?? "", a_to = query.get("a_to") ?? "", b_from = query.get("b_from") ?? "", b_to = query.get("b_to") ?? "";
  const [span, setSpan] = useState<[string, string] | null>(null);
  const storeId = (props.af as { store_id: string }).store_id;
  // default periods: the earlier and the later half of the days with data (newest 5000 sessions)
  useEffect(() => {
    if (a_from && b_from) return;
    load(() => api.GET("/api/sessions", { params: { query: { store_id: storeId, limit: 5000 } } })).then((r) => {
      if (r.state !== "ok" || !r.data.length) return;
      const days = r.data.map((s) => s.start_ts.slice(0, 10)).sort();
      setSpan([days[0], days[days.length - 1]]);
    });
  }, [storeId]);
  const periods = useMemo(() => {
    if (a_from && a_to && b_from && b_to) return { a_from, a_to, b_from, b_to };
    if (!span) return null;
    const day = (iso: string) => Date.parse(iso + "T00:00:00Z") / 86400000;
    const iso = (d: number) => new Date(d * 86400000).toISOString().slice(0, 10);
    const d0 = day(span[0]), d1 = day(span[1]);
    const mid = Math.floor((d0 + d1) / 2);
    return { a_from: iso(d0), a_to: iso(mid), b_from: iso(Math.min(d1, mid + 1)), b_to: iso(d1) };
  }, [a_from, a_to, b_from, b_to, span]);
  const [cmp, retry] = useLoad(
    () =>
      periods
        ? load(() => api.GET("/api/analytics/compare", { params: { query: { ...(props.af as { store_id: string }), ...periods } } }))
        : Promise.resolve({ state: "loading" as const }),
    [props.fkey, JSON.stringify(periods)],
  );
  const set = (k: string, v: string) => {
    const q = new URLSearchParams(query);
    const p = periods ?? { a_from: "", a_to: "", b_from: "", b_to: "" };
    for (const [kk, vv] of Object.entries({ ...p, [k]: v })) if (vv) q.set(kk, vv);
    navigate(`/dashboard?${q}`, true);
  };
  const c = cmp.state === "ok" ? cmp.data : null;
  const fig = useMemo<PlotlyFigure | null>(() => {
    if (!c || !c.zones.length) return null;
    const zs = c.zones.slice().sort((x, y) => Math.abs(y.share_diff) - Math.abs(x.share_diff));
    return {
      data: [
        { type: "bar", name: "Period A", y: zs.map((z) => z.zone_name), x: zs.map((z) => z.a.share_of_time * 100), orientation: "h", marker: { color: OKABE_ITO[4] } },
        { type: "bar", name: "Period B", y: zs.map((z) => z.zone_name), x: zs.map((z) => z.b.share_of_time * 100), orientation: "h", marker: { color: OKABE_ITO[1] } },
      ],
      layout: { barmode: "group", xaxis: { title: { text: "% of time in zones" } }, yaxis: { automargin: true, autorange: "reversed" }, legend: { orientation: "h", y: 1.08 }, margin: { l: 120, r: 16, t: 24, b: 40 } },
    };
  }, [c]);
  return (
    <Panel
      title="Compare two periods"
      id="compare-panel"
      wide
      actions={
        props.exports &&
        c && (
          <ClientCsv
            label="the period comparison"
            filename="compare.csv"
            header={["zone_id", "zone", "a_total_s", "b_total_s", "a_share", "b_share", "share_diff", "a_visits", "b_visits", "visits_diff"]}
            rows={c.zones.map((z) => [z.zone_id, z.zone_name, z.a.total_s, z.b.total_s, z.a.share_of_time, z.b.share_of_time, z.share_diff, z.a.visits, z.b.visits, z.visits_diff])}
          />
        )
      }
    >
      <div class="form-row">
        <fieldset class="period">
          <legend>Period A</legend>
          <input type="date" aria-label="Period A from" value={periods?.a_from ?? ""} onChange={(e) => set("a_from", e.currentTarget.value)} />
          <span aria-hidden="true">–</span>
          <input type="date" aria-label="Period A to" value={periods?.a_to ?? ""} onChange={(e) => set("a_to", e.currentTarget.value)} />
        </fieldset>
        <fieldset class="period">
          <legend>Period B</legend>
          <input type="date" aria-label="Period B from" value={periods?.b_from ?? ""} onChange={(e) => set("b_from", e.currentTarget.value)} />
          <span aria-hidden="true">–</span>
          <input type="date" aria-label="Period B to" value={periods?.b_to ?? ""} onChange={(e) => set("b_to", e.currentTarget.value)} />
        </fieldset>
      </div>
      {!periods && <Empty>Pick two periods to compare.</Empty>}
      {periods && cmp.state === "loading" && <Loading what="the comparison" />}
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
          {fig ? <Plot figure={fig} label="Share of time per zone in period A and period B" height={Math.max(240, c.zones.length * 30 + 80)} /> : <Empty>No zone time in either period.</Empty>}
        </>
      )}
    </Panel>
  );
}

function ExportsPanel(props: { af: object; metric: Metric; normalize: Normalize }) {
  const q = props.af as Record<string, unknown>;
  const rows: [string, "trajectories" | "visits" | "dwell" | "transitions" | "heatmap", string, Record<string, unknown>][] = [
    ["Trajectory points", "trajectories", "every localized point of the matching sessions", q],
    ["Zone visits", "visits", "one row per visit: session, zone, entry, exit, seconds", q],
    ["Dwell per zone", "dwell", "the dwell table above", q],
    ["Transitions", "transitions", "zone-to-zone counts and probabilities", q],
    ["Heatmap cells", "heatmap", "the heatmap grid as shown", { ...q, metric: props.metric, normalize: props.normalize }],
  ];
  return (
    <Panel title="Exports with the current filters" id="exports-panel" wide>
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
