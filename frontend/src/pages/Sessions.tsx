import { api, load, type Session } from "../api/client";
import { can, useAuth } from "../auth";
import { ClientCsv } from "../components/ExportLinks";
import { navigate, useLocation } from "../router";
import { SOURCES } from "../filters";
import { useLoad, useStores } from "../stores";
import { Empty, ErrorBox, Link, Loading, StatusBadge, fmtDate, fmtDuration, fmtMB, fmtNum } from "../components/ui";

const PAGE = 50;
const STATUSES = ["", "pending", "processing", "written", "ready", "needs_review", "failed"];
const SOURCE_CHOICES = ["", ...SOURCES];

export function SessionsPage() {
  const { query } = useLocation();
  const stores = useStores();
  const auth = useAuth();
  const storeId = query.get("store_id") ?? "";
  const status = query.get("status") ?? "";
  const source = query.get("source") ?? "";
  const offset = Number(query.get("offset") ?? 0) || 0;

  const [sessions, retry] = useLoad(
    () =>
      load(() =>
        api.GET("/api/sessions", {
          params: {
            query: {
              store_id: storeId || undefined,
              status: status || undefined,
              source: source || undefined,
              limit: PAGE + 1,
              offset,
            },
          },
        }),
      ),
    [storeId, status, source, offset],
  );

  function setParam(name: string, value: string) {
    const q = new URLSearchParams(query);
    if (value) q.set(name, value);
    else q.delete(name);
    if (name !== "offset") q.delete("offset");
    navigate(`/sessions${q.toString() ? "?" + q : ""}`, true);
  }

  const storeName = (id: string) =>
    stores.state === "ok" ? (stores.data.find((s) => s.id === id)?.name ?? id) : id;

  return (
    <div class="page">
      <h1>
        Sessions
        {can(auth, "export") && sessions.state === "ok" && sessions.data.length > 0 && (
          <ClientCsv
            label="this page of sessions"
            filename="sessions.csv"
            header={["id", "status", "store_id", "start_ts", "duration_s", "distance_m", "frames", "source"]}
            rows={sessions.data.slice(0, PAGE).map((x) => [x.id, x.status, x.store_id, x.start_ts, x.duration_s, x.distance_m, x.frames, x.source])}
          />
        )}
      </h1>
      <form class="filters" onSubmit={(e) => e.preventDefault()} aria-label="Session filters">
        <label>
          Store
          <select value={storeId} onChange={(e) => setParam("store_id", e.currentTarget.value)}>
            <option value="">All stores</option>
            {stores.state === "ok" &&
              stores.data.map((s) => (
                <option key={s.id} value={s.id}>
                  {s.name}
                </option>
              ))}
          </select>
        </label>
        <label>
          Status
          <select value={status} onChange={(e) => setParam("status", e.currentTarget.value)}>
            {STATUSES.map((s) => (
              <option key={s} value={s}>
                {s || "Any status"}
              </option>
            ))}
          </select>
        </label>
        <label>
          Source
          <select value={source} onChange={(e) => setParam("source", e.currentTarget.value)}>
            {SOURCE_CHOICES.map((s) => (
              <option key={s} value={s}>
                {s ? s.replace("_", " ") : "Any source"}
              </option>
            ))}
          </select>
        </label>
      </form>
      {sessions.state === "loading" && <Loading what="sessions" />}
      {sessions.state === "error" && <ErrorBox message={sessions.message} retry={retry} />}
      {sessions.state === "missing" && <Empty>This server does not list sessions.</Empty>}
      {sessions.state === "ok" && sessions.data.length === 0 && (
        <Empty>
          No sessions match. <Link href="/upload">Upload a cart video</Link> to create one.
        </Empty>
      )}
      {sessions.state === "ok" && sessions.data.length > 0 && (
        <>
          <div class="table-wrap">
            <table data-testid="sessions-table">
              <thead>
                <tr>
                  <th scope="col">Session</th>
                  <th scope="col">Status</th>
                  <th scope="col">File</th>
                  <th scope="col">Store</th>
                  <th scope="col">Started</th>
                  <th scope="col" class="num">Duration</th>
                  <th scope="col" class="num">Distance</th>
                  <th scope="col">Source</th>
                  <th scope="col" class="num" title="Share of frames localized, discounted by position uncertainty">
                    Quality
                  </th>
                </tr>
              </thead>
              <tbody>
                {sessions.data.slice(0, PAGE).map((s: Session) => (
                  <tr key={s.id}>
                    <td>
                      <Link href={`/sessions/${encodeURIComponent(s.id)}`}>{s.id}</Link>
                    </td>
                    <td>
                      <StatusBadge status={s.status} />
                      {s.status === "failed" && s.error && <div class="error-text small">{s.error}</div>}
                      {s.status === "needs_review" && reviewReason(s) && (
                        <div class="warning-text small">{reviewReason(s)}</div>
                      )}
                    </td>
                    <td data-testid="session-file">
                      {s.file_name ?? <span class="muted">{s.source === "localized" ? "—" : "no upload"}</span>}
                      {s.file_size_bytes != null && <div class="muted small">{fmtMB(s.file_size_bytes)}</div>}
                    </td>
                    <td>{storeName(s.store_id)}</td>
                    <td>{fmtDate(s.start_ts)}</td>
                    <td class="num">{fmtDuration(s.duration_s)}</td>
                    <td class="num">{fmtNum(s.distance_m, 0, " m")}</td>
                    <td>{s.source.replace("_", " ")}</td>
                    <td class="num" data-testid="session-quality">
                      <QualityCell session={s} />
                    </td>
                  </tr>
                ))}
              </tbody>
            </table>
          </div>
          <nav class="pager" aria-label="Pages">
            <button type="button" disabled={offset === 0} onClick={() => setParam("offset", String(Math.max(0, offset - PAGE)))}>
              ← Newer
            </button>
            <span class="muted">
              {offset + 1}–{offset + Math.min(PAGE, sessions.data.length)}
            </span>
            <button
              type="button"
              disabled={sessions.data.length <= PAGE}
              onClick={() => setParam("offset", String(offset + PAGE))}
            >
              Older →
            </button>
          </nav>
        </>
      )}
    </div>
  );
}

export type Quality = {
  frames: number;
  unlocalized_frames: number;
  localized_share: number;
  mean_sigma_m: number | null;
  mean_zone_confidence: number | null;
  score: number;
};

/** The quality figures the API stores in a localized session's summary, if any. */
export function sessionQuality(s: Session): Quality | null {
  const q = (s.summary as Record<string, unknown> | null)?.quality;
  return q && typeof q === "object" ? (q as Quality) : null;
}

export function reviewReason(s: Session): string | null {
  const r = (s.summary as Record<string, unknown> | null)?.review_reason;
  return typeof r === "string" ? r : null;
}

function QualityCell({ session }: { session: Session }) {
  const q = sessionQuality(session);
  if (!q) return <span class="muted">—</span>;
  const sigma = q.mean_sigma_m != null ? `, mean ±${q.mean_sigma_m.toFixed(2)} m` : "";
  return (
    <span title={`${Math.round(100 * q.localized_share)} % of frames localized${sigma}`}>
      {q.score.toFixed(0)}
    </span>
  );
}
