// What every dashboard panel gets: the typed API filters (generated from the OpenAPI
// schema), the page's filter state, the URL query for panel options, and the role's rights.
import type { ComponentChildren } from "preact";
import type { AnalyticsFilters } from "../../api/client";
import { WEEKDAYS, invented, type Filters } from "../../filters";
import { navigate } from "../../router";

export interface PanelProps {
  /** the API's filter query parameters */
  af: AnalyticsFilters;
  /** a stable key of `af` (and the pass-through threshold) for reloading on change */
  fkey: string;
  /** pass-through threshold for dwell, visits and flows (s) */
  minVisit: number;
  filters: Filters;
  query: URLSearchParams;
  exports: boolean;
}

/** Set one panel option in the URL (replaces history: options are not navigation). */
export function setParam(query: URLSearchParams, k: string, v: string | null): void {
  const q = new URLSearchParams(query);
  if (v) q.set(k, v);
  else q.delete(k);
  navigate(`/dashboard?${q}`, true);
}

/** Which filter to loosen, in words, for an empty selection. */
export function loosenHint(f: Filters): string {
  const tips: string[] = [];
  if (f.date_from || f.date_to) tips.push(`widen the dates (${f.date_from ?? "…"} – ${f.date_to ?? "…"})`);
  if (f.hour_from != null && f.hour_to != null) {
    tips.push(`choose more hours than ${String(f.hour_from).padStart(2, "0")}:00–${String(f.hour_to).padStart(2, "0")}:59`);
  }
  if (f.weekdays.length) tips.push(`tick more weekdays than ${f.weekdays.map((d) => WEEKDAYS[d - 1]).join(", ")}`);
  if (!invented(f).length) tips.push("include simulated sessions under Source (they are labelled as such)");
  if (!tips.length) return "No data has been recorded for this store yet: upload a video to start.";
  return `Try to ${tips.join(", or ")}.`;
}

/**
 * The one empty state of every chart. With no session in the selection it says so and names
 * the filter to loosen; with sessions but nothing to draw it says what is missing.
 */
export function NoMatch(props: { filters: Filters; sessions?: number | null; children?: ComponentChildren }) {
  const none = props.sessions === 0;
  return (
    <div class="state empty" data-testid="no-match">
      {none ? <strong>No sessions match these filters.</strong> : props.children}
      {props.sessions !== undefined && !none ? null : <span class="hint">{loosenHint(props.filters)}</span>}
    </div>
  );
}
