// Dashboard filters live in the URL (shareable, survive reloads) and map 1:1 to
// the analytics API's query parameters.
import type { AnalyticsFilters } from "./api/client";

/** A data source, typed from the API schema (backend.domain.trajectory.Source). */
export type Source = NonNullable<AnalyticsFilters["sources"]>[number];
// Every source once: tsc fails here when the backend adds or drops one.
const EVERY_SOURCE: Record<Source, true> = { localized: true, simulated: true, ground_truth: true };
export const SOURCES = Object.keys(EVERY_SOURCE) as Source[];
/** Real data by default: simulated and ground-truth sessions are opt-in (the page says so). */
export const DEFAULT_SOURCES: Source[] = ["localized"];
export const WEEKDAYS = ["Mon", "Tue", "Wed", "Thu", "Fri", "Sat", "Sun"];

export interface Filters {
  store_id: string;
  date_from: string | null;
  date_to: string | null;
  hour_from: number | null;
  hour_to: number | null;
  weekdays: number[];
  sources: Source[];
}

function ints(s: string | null, lo: number, hi: number): number[] {
  if (!s) return [];
  return [...new Set(s.split(",").map(Number))].filter((n) => Number.isInteger(n) && n >= lo && n <= hi).sort((a, b) => a - b);
}

const DATE = /^\d{4}-\d{2}-\d{2}$/;

export function readFilters(q: URLSearchParams, fallbackStore: string): Filters {
  const hours = (q.get("hours") ?? "").match(/^(\d{1,2})-(\d{1,2})$/);
  const df = q.get("date_from"), dt = q.get("date_to");
  return {
    store_id: q.get("store_id") || fallbackStore,
    date_from: df && DATE.test(df) ? df : null,
    date_to: dt && DATE.test(dt) ? dt : null,
    hour_from: hours ? Math.min(23, Number(hours[1])) : null,
    hour_to: hours ? Math.min(23, Number(hours[2])) : null,
    weekdays: ints(q.get("weekdays"), 1, 7),
    sources: readSources(q.get("sources")),
  };
}

function readSources(raw: string | null): Source[] {
  const got = (raw ?? "").split(",").filter((s): s is Source => (SOURCES as string[]).includes(s));
  return got.length ? SOURCES.filter((s) => got.includes(s)) : [...DEFAULT_SOURCES];
}

/** The sources other than real (localized) ones that a selection includes. */
export function invented(f: Filters): Source[] {
  return f.sources.filter((s) => s !== "localized");
}

/** Write filters into a query string, keeping the other (panel) parameters. */
export function writeFilters(f: Filters, base: URLSearchParams): URLSearchParams {
  const q = new URLSearchParams(base);
  const set = (k: string, v: string | null) => (v ? q.set(k, v) : q.delete(k));
  set("store_id", f.store_id);
  set("date_from", f.date_from);
  set("date_to", f.date_to);
  set("hours", f.hour_from != null && f.hour_to != null ? `${f.hour_from}-${f.hour_to}` : null);
  set("weekdays", f.weekdays.length ? f.weekdays.join(",") : null);
  const isDefault = f.sources.length === DEFAULT_SOURCES.length && DEFAULT_SOURCES.every((s) => f.sources.includes(s));
  set("sources", f.sources.length && !isDefault ? f.sources.join(",") : null);
  return q;
}

/** Hours from..to inclusive; a wrap-around range (22-2) spans midnight. */
export function hourList(f: Filters): number[] | undefined {
  if (f.hour_from == null || f.hour_to == null) return undefined;
  const out: number[] = [];
  for (let h = f.hour_from; ; h = (h + 1) % 24) {
    out.push(h);
    if (h === f.hour_to || out.length > 24) break;
  }
  return out.length >= 24 ? undefined : out;
}

/** The API's filter query parameters (typed by the generated schema). */
export function apiFilters(f: Filters): AnalyticsFilters {
  return {
    store_id: f.store_id,
    date_from: f.date_from ?? undefined,
    date_to: f.date_to ?? undefined,
    hours: hourList(f),
    weekdays: f.weekdays.length ? f.weekdays : undefined,
    sources: f.sources.length ? f.sources : DEFAULT_SOURCES,
    // Days and hours are UTC in the dashboard (its labels say so).
    tz: "UTC",
  };
}

/** Query string in the API's form: arrays as repeated keys (hours=8&hours=9). */
export function toQueryString(params: Record<string, unknown>): string {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(params)) {
    if (v == null || v === "") continue;
    if (Array.isArray(v)) v.forEach((x) => q.append(k, String(x)));
    else q.set(k, String(v));
  }
  return q.toString();
}
