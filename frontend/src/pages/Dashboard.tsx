// The store dashboard: one component per panel (pages/dashboard/), all driven by one typed
// filter object (the API's AnalyticsFilters from the generated OpenAPI schema) kept in the URL.
import { useEffect, useMemo, useState } from "preact/hooks";
import type { AnalyticsFilters, Store } from "../api/client";
import { can, useAuth } from "../auth";
import { apiFilters, invented, readFilters, writeFilters, type Filters } from "../filters";
import { navigate, useLocation } from "../router";
import { useStores } from "../stores";
import { Banner, Empty, ErrorBox, Loading } from "../components/ui";
import { ComparePanel } from "./dashboard/ComparePanel";
import { DwellPanel } from "./dashboard/DwellPanel";
import { ExportsPanel } from "./dashboard/ExportsPanel";
import { FilterBar, MIN_VISITS } from "./dashboard/FilterBar";
import { HeatmapPanel, type Metric, type Normalize } from "./dashboard/HeatmapPanel";
import { OccupancyPanel } from "./dashboard/OccupancyPanel";
import { StopsPanel } from "./dashboard/StopsPanel";
import { TransitionsPanel } from "./dashboard/TransitionsPanel";
import type { PanelProps } from "./dashboard/common";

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

const SOURCE_NAMES = { localized: "real", simulated: "simulated", ground_truth: "ground-truth" } as const;

function Dashboard(props: { store: Store; stores: Store[]; filters: Filters; query: URLSearchParams }) {
  const { store, filters, query } = props;
  const auth = useAuth();
  const af: AnalyticsFilters = useMemo(() => apiFilters(filters), [JSON.stringify(filters)]);
  const mvRaw = query.get("min_visit_s");
  const minVisit = mvRaw !== null && MIN_VISITS.includes(Number(mvRaw)) ? Number(mvRaw) : 5;
  const metric = (query.get("metric") as Metric) || "occupancy";
  const normalize = (query.get("normalize") as Normalize) || "seconds";
  const panel: PanelProps = { af, fkey: `${JSON.stringify(af)}|${minVisit}`, minVisit, filters, query, exports: can(auth, "export") };
  // First paint: the heatmap (the first screen) loads alone; the panels below it start once it
  // is drawn (or after 1 s), so their requests and plotly's 4.6 MB do not delay it.
  const [rest, setRest] = useState(false);
  useEffect(() => {
    const t = setTimeout(() => setRest(true), 1000);
    return () => clearTimeout(t);
  }, []);
  const extra = invented(filters);

  return (
    <div class="page">
      <h1>{store.name}: store dashboard</h1>
      {extra.length > 0 && (
        <Banner testId="simulated-banner">
          <strong>Not only real data:</strong> this view includes {extra.map((s) => SOURCE_NAMES[s]).join(" and ")} sessions
          {filters.sources.includes("localized") ? " alongside the real (localized) ones" : " and no real ones"}. Figures describe the generator, not the store.{" "}
          <button type="button" class="link-button" onClick={() => navigate(`/dashboard?${writeFilters({ ...filters, sources: ["localized"] }, query)}`, true)}>
            Show real sessions only
          </button>
        </Banner>
      )}
      <FilterBar stores={props.stores} filters={filters} query={query} minVisit={minVisit} />
      <div class="dash-grid">
        <HeatmapPanel {...panel} store={store} metric={metric} normalize={normalize} onSettled={() => setRest(true)} />
        {rest && (
          <>
            <DwellPanel {...panel} />
            <TransitionsPanel {...panel} />
            <OccupancyPanel {...panel} />
            <StopsPanel {...panel} />
            <ComparePanel {...panel} />
            {panel.exports && <ExportsPanel {...panel} metric={metric} normalize={normalize} />}
          </>
        )}
      </div>
    </div>
  );
}
