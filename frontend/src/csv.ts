// The browser's CSV writer: the same formula guard as the server's `escape_cell`
// (backend/analytics/exports.py); tests/analytics/csv_guard_cases.json holds the cases
// both are tested on (tests/analytics/test_exports.py runs this file under Node).

// A spreadsheet runs a cell starting with one of these as a formula (CSV injection).
const FORMULA_PREFIXES = ["=", "+", "-", "@", "\t", "\r"];

export type CsvValue = string | number | boolean | null | undefined;

/** One cell as the server writes it: text that looks like a formula gets a leading quote. */
export function csvCell(v: CsvValue): string {
  if (v == null) return "";
  if (typeof v === "boolean") return v ? "true" : "false";
  if (typeof v === "number") {
    // a number is a number, never a formula, even when negative; -0 reads 0
    if (!isFinite(v)) return "";
    return String(v === 0 ? 0 : v);
  }
  const s = String(v);
  return FORMULA_PREFIXES.some((p) => s.startsWith(p)) ? `'${s}` : s;
}

/** RFC 4180 quoting of a guarded cell. */
function quoted(cell: string): string {
  return /[",\r\n]/.test(cell) ? `"${cell.replace(/"/g, '""')}"` : cell;
}

/** A whole CSV document (CRLF line ends, like the server's). */
export function toCsv(header: string[], rows: CsvValue[][]): string {
  return [header, ...rows].map((r) => r.map((v) => quoted(csvCell(v))).join(",")).join("\r\n") + "\r\n";
}
