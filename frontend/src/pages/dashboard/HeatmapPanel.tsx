// Where carts spend time: a smoothed heat over walkable floor (shelves drawn on top, no heat
// inside them), or each zone filled by its share of dwell time. Hover says value and zone.
import { useEffect, useMemo, useState } from "preact/hooks";
import { api, load, type DwellResult, type HeatmapGrid, type Store } from "../../api/client";
import { FloorPlan, insidePolygon, obstacles } from "../../components/FloorPlan";
import { ExportLinks } from "../../components/ExportLinks";
import { HEAT_CSS, heat } from "../../components/colors";
import { Empty, ErrorBox, Loading, Panel, fmtNum, fmtPct } from "../../components/ui";
import { useLoad } from "../../stores";
import { NoMatch, setParam, type PanelProps } from "./common";

export type Metric = "occupancy" | "visits";
export type Normalize = "seconds" | "per_session" | "percent";
type View = "heat" | "zones";

const NORMALIZE_WORDS: Record<Normalize, string> = { seconds: "seconds", per_session: "per session", percent: "% of total" };

export function heatUnit(metric: Metric, normalize: Normalize, cellM: number): string {
  const base =
    metric === "visits"
      ? normalize === "percent" ? "% of visits" : normalize === "per_session" ? "visits per session" : "visits"
      : normalize === "percent" ? "% of time" : normalize === "per_session" ? "s per session" : "s";
  return `${base} per ${cellM === 1 ? "m²" : `${cellM} m cell`}`;
}

function zoneAt(store: Store, x: number, y: number): string {
  const z = store.zones.find((z) => insidePolygon(z.polygon, x, y));
  return z ? z.name.split(":")[0] : "outside the zones";
}

export function HeatmapPanel(props: PanelProps & { store: Store; metric: Metric; normalize: Normalize; onSettled?: () => void }) {
  const { store, metric, normalize, query, af } = props;
  const view: View = query.get("heat_view") === "zones" ? "zones" : "heat";
  const [grid, retry, busy] = useLoad(
    () =>
      view === "heat"
        ? load(() => api.GET("/api/analytics/heatmap", { params: { query: { ...af, metric, normalize, format: "grid" } } }))
        : Promise.resolve({ state: "loading" as const }),
    [props.fkey, metric, normalize, view],
  );
  const [dwell, retryDwell, busyDwell] = useLoad(
    () =>
      view === "zones"
        ? load(() => api.GET("/api/analytics/dwell", { params: { query: { ...af, min_visit_s: props.minVisit } } }))
        : Promise.resolve({ state: "loading" as const }),
    [props.fkey, props.minVisit, view],
  );
  const [hover, setHover] = useState<{ x: number; y: number } | null>(null);
  const settled = (view === "heat" ? grid : dwell).state !== "loading";
  useEffect(() => {
    if (settled) requestAnimationFrame(() => props.onSettled?.());
  }, [settled]);
  // format=grid always answers a HeatmapGrid (the union covers format=figure)
  const g = grid.state === "ok" && "values" in grid.data ? (grid.data as HeatmapGrid) : null;
  const unit = heatUnit(metric, normalize, g?.cell_m ?? 1);
  const d: DwellResult | null = dwell.state === "ok" ? dwell.data : null;
  const shareMax = d ? Math.max(0, ...d.zones.map((z) => z.share_of_time)) : 0;
  const zoneFill = useMemo(() => {
    if (!d || !shareMax) return undefined;
    const m = new Map<number, string>();
    for (const z of d.zones) m.set(z.zone_id, `rgb(${heat(Math.sqrt(z.share_of_time / shareMax)).join(",")})`);
    return m;
  }, [d, shareMax]);
  const shelves = useMemo(() => obstacles(store), [store]);

  let tip: string[] | null = null;
  if (hover) {
    const zone = zoneAt(store, hover.x, hover.y);
    if (shelves.some((o) => insidePolygon(o.polygon, hover.x, hover.y))) tip = ["Shelf", "carts cannot stand here"];
    else if (view === "heat" && g) {
      const ix = Math.floor((hover.x - g.extent[0]) / g.cell_m), iy = Math.floor((hover.y - g.extent[2]) / g.cell_m);
      const v = g.values[iy]?.[ix] ?? 0;
      tip = [zone, `${fmtNum(v, v < 10 ? 2 : 0)} ${unit}`];
    } else if (view === "zones" && d) {
      const z = d.zones.find((z) => store.zones.find((s) => s.zone_index === z.zone_id && insidePolygon(s.polygon, hover.x, hover.y)));
      tip = z ? [z.zone_name.split(":")[0], `${fmtPct(z.share_of_time)} of dwell time`] : [zone, "no dwell"];
    }
  }
  const left = hover ? `${(hover.x / store.width_m) * 100}%` : "0";
  const top = hover ? `${(1 - hover.y / store.height_m) * 100}%` : "0";
  const sessions = view === "heat" ? g?.sessions : d?.sessions;
  const state = view === "heat" ? grid : dwell;

  return (
    <Panel
      title="Where carts spend time"
      id="heatmap-panel"
      wide
      actions={
        <>
          <div class="segmented" role="group" aria-label="Heatmap view">
            {(["heat", "zones"] as View[]).map((v) => (
              <button key={v} type="button" aria-pressed={view === v} onClick={() => setParam(query, "heat_view", v === "heat" ? null : v)}>
                {v === "heat" ? "Heat" : "Zones"}
              </button>
            ))}
          </div>
          {view === "heat" && (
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
              {props.exports && <ExportLinks dataset="heatmap" query={{ ...af, metric, normalize }} label="the heatmap" />}
            </>
          )}
        </>
      }
    >
      {state.state === "loading" && <Loading what={view === "heat" ? "the heatmap" : "dwell per zone"} />}
      {state.state === "error" && <ErrorBox message={state.message} retry={view === "heat" ? retry : retryDwell} />}
      {state.state === "missing" && <Empty>Heatmaps are not available on this server.</Empty>}
      {(g || d) && (
        <div
          class="heatmap"
          aria-busy={view === "heat" ? busy : busyDwell}
          data-testid="heatmap"
          data-view={view}
          data-sessions={sessions ?? 0}
          data-total={g ? g.total.toFixed(3) : ""}
          data-busy={(view === "heat" ? busy : busyDwell) ? "1" : "0"}
        >
          {sessions === 0 && <NoMatch filters={props.filters} sessions={0} />}
          <div style={{ position: "relative" }}>
            <FloorPlan
              store={store}
              heatmap={view === "heat" && g && g.sessions ? g : null}
              zoneFill={view === "zones" ? (zoneFill ?? new Map()) : undefined}
              shelves
              onHover={setHover}
              label={
                view === "heat"
                  ? `Heatmap of ${metric === "visits" ? "visits" : "time"} over the floor plan of ${store.name}, ${sessions ?? 0} sessions`
                  : `Share of dwell time per zone in ${store.name}, ${sessions ?? 0} sessions`
              }
            />
            {tip && (
              <div class="heat-tip" role="tooltip" data-testid="heat-tip" style={{ left, top }}>
                <strong>{tip[0]}</strong>
                {tip[1]}
              </div>
            )}
          </div>
          <div class="legend-row">
            <div class="colorbar" data-testid="heat-legend">
              <span>0</span>
              <span class="ramp" style={{ background: HEAT_CSS }} aria-hidden="true" />
              {view === "heat" && g && (
                <span>
                  ≥ {fmtNum(g.color_max, g.color_max < 10 ? 2 : 0)} {unit}
                </span>
              )}
              {view === "zones" && <span>{fmtPct(shareMax)} of dwell time (the busiest zone)</span>}
            </div>
            <span class="small">
              <span class="legend-shelf" aria-hidden="true" /> shelves
            </span>
          </div>
          <p class="muted small">
            {view === "heat" && g
              ? `${g.sessions} sessions · colour ∝ square root, capped at the ${g.percentile}th percentile so one busy spot does not wash out the rest; pale and see-through where carts rarely go.`
              : `${sessions ?? 0} sessions · each zone coloured by its share of the time carts spent in zones (visits of at least ${props.minVisit} s).`}
          </p>
        </div>
      )}
    </Panel>
  );
}
