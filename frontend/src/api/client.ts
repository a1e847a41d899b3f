// The typed API client: every path, parameter and response type comes from the
// generated schema.d.ts (openapi-typescript), never from hand-kept interfaces.
import createClient, { type Middleware } from "openapi-fetch";
import type { components, paths } from "./schema";

export type Schemas = components["schemas"];
export type Store = Schemas["StoreOut"];
export type Zone = Schemas["ZoneOut"];
export type Session = Schemas["SessionOut"];
export type Job = Schemas["JobOut"];
export type Trajectory = Schemas["TrajectoryOut"];
export type HeatmapGrid = Schemas["HeatmapGrid"];
export type DwellResult = Schemas["DwellResult"];
export type TransitionsResult = Schemas["TransitionsResult"];
export type OccupancyResult = Schemas["OccupancyResult"];
export type CompareResult = Schemas["CompareResult"];
export type PlotlyFigure = Schemas["PlotlyFigure"];
export type UploadOut = Schemas["UploadOut"];
export type AnalyticsFilters = Schemas["AnalyticsFilters"];
export type ExportDataset =
  paths["/api/analytics/export/{dataset}.{fmt}"]["get"]["parameters"]["path"]["dataset"];

const UNSAFE = new Set(["POST", "PUT", "PATCH", "DELETE"]);

/** The egocart_csrf cookie the API sets at login; sent back as X-CSRF-Token. */
export function csrfToken(): string {
  const m = document.cookie.match(/(?:^|;\s*)egocart_csrf=([^;]*)/);
  return m ? decodeURIComponent(m[1]) : "";
}

const csrf: Middleware = {
  onRequest({ request }) {
    if (UNSAFE.has(request.method)) {
      const token = csrfToken();
      if (token) request.headers.set("X-CSRF-Token", token);
    }
    return request;
  },
};

// A 401 anywhere but the sign-in routes means the session ended: auth.ts shows the login page.
const expiry: Middleware = {
  onResponse({ request, response }) {
    if (response.status === 401 && !new URL(request.url).pathname.startsWith("/api/auth/")) {
      window.dispatchEvent(new Event("egocart:unauthorized"));
    }
    return response;
  },
};

export const api = createClient<paths>({ baseUrl: "", credentials: "same-origin" });
api.use(csrf, expiry);

/** Turn any API error body (FastAPI detail string or validation list) into words. */
export function errorText(error: unknown, status?: number): string {
  if (error == null) return status ? `The server answered ${status}.` : "Unknown error.";
  if (typeof error === "string") return error;
  const detail = (error as { detail?: unknown }).detail;
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) {
    return detail
      .map((d: { loc?: unknown[]; msg?: string }) => {
        const where = (d.loc ?? []).filter((p) => p !== "query" && p !== "body").join(".");
        return where ? `${where}: ${d.msg}` : String(d.msg);
      })
      .join("; ");
  }
  if (error instanceof Error) {
    return error.message.includes("fetch")
      ? "The server could not be reached. Check the connection and try again."
      : error.message;
  }
  return JSON.stringify(error);
}

/** Result of a call that may hit an endpoint this server does not have yet. */
export type Loaded<T> =
  | { state: "loading" }
  | { state: "ok"; data: T }
  | { state: "missing" }
  | { state: "error"; message: string };

/** Unwrap an openapi-fetch result; 404 means "not there" (an empty state), not a crash. */
export function unwrap<T>(r: { data?: T; error?: unknown; response: Response }): Loaded<T> {
  if (r.response.status === 404) return { state: "missing" };
  if (r.error !== undefined || r.data === undefined) {
    return { state: "error", message: errorText(r.error, r.response.status) };
  }
  return { state: "ok", data: r.data };
}

/** Run a call and never throw: network failures become words. */
export async function load<T>(
  call: () => Promise<{ data?: T; error?: unknown; response: Response }>,
): Promise<Loaded<T>> {
  try {
    return unwrap(await call());
  } catch (e) {
    return { state: "error", message: errorText(e) };
  }
}
