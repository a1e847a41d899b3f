import type { ExportDataset } from "../api/client";
import { toCsv, type CsvValue } from "../csv";
import { toQueryString } from "../filters";

/** CSV and Parquet downloads of one analytics dataset with the current filters. */
/** The generic datasets and the views that have their own export route. */
export type Exportable = ExportDataset | "occupancy" | "stops" | "compare";

export function ExportLinks(props: { dataset: Exportable; query: object; label?: string }) {
  const qs = toQueryString(props.query as Record<string, unknown>);
  const href = (fmt: "csv" | "parquet") => `/api/analytics/export/${props.dataset}.${fmt}?${qs}`;
  const what = props.label ?? props.dataset;
  return (
    <span class="exports">
      <a class="button small" href={href("csv")} download data-testid={`export-${props.dataset}-csv`} aria-label={`Download ${what} as CSV`}>
        CSV
      </a>
      <a class="button small" href={href("parquet")} download aria-label={`Download ${what} as Parquet`}>
        Parquet
      </a>
    </span>
  );
}

/** A CSV built in the browser from data already on screen (for views without a server export). */
export function ClientCsv(props: { rows: CsvValue[][]; header: string[]; filename: string; label: string }) {
  function download() {
    // the same formula guard as every server export (csv.ts)
    const text = toCsv(props.header, props.rows);
    const url = URL.createObjectURL(new Blob([text], { type: "text/csv" }));
    const a = document.createElement("a");
    a.href = url;
    a.download = props.filename;
    document.body.appendChild(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 1000);
  }
  return (
    <button type="button" class="button small" onClick={download} aria-label={`Download ${props.label} as CSV`}>
      CSV
    </button>
  );
}
