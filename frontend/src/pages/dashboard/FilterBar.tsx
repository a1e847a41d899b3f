import type { Store } from "../../api/client";
import { SOURCES, WEEKDAYS, writeFilters, type Filters, type Source } from "../../filters";
import { navigate } from "../../router";
import { setParam } from "./common";

export const MIN_VISITS = [0, 2, 5, 10, 30, 60];
const SOURCE_WORDS: Record<Source, string> = { localized: "real (localized)", simulated: "simulated", ground_truth: "ground truth" };

function setFilters(f: Filters, query: URLSearchParams) {
  navigate(`/dashboard?${writeFilters(f, query)}`, true);
}

export function FilterBar({ stores, filters, query, minVisit }: { stores: Store[]; filters: Filters; query: URLSearchParams; minVisit: number }) {
  const update = (p: Partial<Filters>) => setFilters({ ...filters, ...p }, query);
  const toggle = <T,>(xs: T[], x: T) => (xs.includes(x) ? xs.filter((y) => y !== x) : [...xs, x]);
  const hours = Array.from({ length: 24 }, (_, h) => h);
  // the range cannot be inverted: each input's min/max is the other end, and a date typed
  // past the other end moves that end along
  const setFrom = (v: string) => update({ date_from: v || null, date_to: v && filters.date_to && filters.date_to < v ? v : filters.date_to });
  const setTo = (v: string) => update({ date_to: v || null, date_from: v && filters.date_from && filters.date_from > v ? v : filters.date_from });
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
        <input type="date" value={filters.date_from ?? ""} max={filters.date_to ?? undefined} onChange={(e) => setFrom(e.currentTarget.value)} data-testid="date-from" />
      </label>
      <label>
        To
        <input type="date" value={filters.date_to ?? ""} min={filters.date_from ?? undefined} onChange={(e) => setTo(e.currentTarget.value)} data-testid="date-to" />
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
            <input
              type="checkbox"
              checked={filters.sources.includes(s)}
              // at least one source stays ticked (none would mean "real only" again)
              disabled={filters.sources.length === 1 && filters.sources[0] === s}
              onChange={() => update({ sources: toggle<Source>(filters.sources, s) })}
              data-testid={`source-${s}`}
            />
            {SOURCE_WORDS[s]}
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
