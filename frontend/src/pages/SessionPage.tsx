import { useEffect, useMemo, useRef, useState } from "preact/hooks";
import { api, load, type Session, type Store, type Trajectory, type Zone } from "../api/client";
import { calls, type Frame } from "../api/calls";
import { can, useAuth } from "../auth";
import { useLoad, useStores } from "../stores";
import { FloorPlan } from "../components/FloorPlan";
import { ExportLinks } from "../components/ExportLinks";
import { Empty, ErrorBox, Link, Loading, Panel, StatusBadge, fmtDate, fmtDuration, fmtMB, fmtNum, fmtPct } from "../components/ui";
import { reviewReason, sessionQuality } from "./Sessions";

const LIVE = new Set(["pending", "processing", "written"]);
const UNLOCALIZED_SIGMA_M = 100; // backend/sessions/quality.py

export function SessionPage({ id }: { id: string }) {
  const stores = useStores();
  const [session, setSession] = useState<Session | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [missing, setMissing] = useState(false);

  // follow a session that is still being processed until it is ready or failed
  useEffect(() => {
    let alive = true;
    let timer = 0;
    const tick = async () => {
      const r = await load(() => api.GET("/api/sessions/{session_id}", { params: { path: { session_id: id } } }));
      if (!alive) return;
      if (r.state === "ok") {
        setSession(r.data);
        setError(null);
        if (LIVE.has(r.data.status)) timer = window.setTimeout(tick, 1500);
      } else if (r.state === "missing") setMissing(true);
      else if (r.state === "error") {
        setError(r.message);
        timer = window.setTimeout(tick, 4000);
      }
    };
    tick();
    return () => {
      alive = false;
      clearTimeout(timer);
    };
  }, [id]);

  if (missing) return <Empty>There is no session “{id}”. <Link href="/sessions">Back to the sessions</Link></Empty>;
  if (!session) return error ? <ErrorBox message={error} /> : <Loading what="the session" />;
  const store = stores.state === "ok" ? stores.data.find((s) => s.id === session.store_id) : undefined;

  return (
    <div class="page">
      <p class="crumbs">
        <Link href="/sessions">Sessions</Link> / {session.id}
      </p>
      <h1>
        Session {session.id} <StatusBadge status={session.status} />
      </h1>
      <dl class="facts" data-testid="session-facts">
        <div>
          <dt>Store</dt>
          <dd>{store?.name ?? session.store_id}</dd>
        </div>
        {session.file_name && (
          <div>
            <dt>File</dt>
            <dd data-testid="session-file">
              {session.file_name} <span class="muted">({fmtMB(session.file_size_bytes)})</span>
            </dd>
          </div>
        )}
        <div>
          <dt>Started</dt>
          <dd>{fmtDate(session.start_ts)}</dd>
        </div>
        <div>
          <dt>Duration</dt>
          <dd>{fmtDuration(session.duration_s)}</dd>
        </div>
        <div>
          <dt>Distance</dt>
          <dd>{fmtNum(session.distance_m, 0, " m")}</dd>
        </div>
        <div>
          <dt>Frames</dt>
          <dd>{session.frames ?? "—"}</dd>
        </div>
        <div>
          <dt>Source</dt>
          <dd>{session.source.replace("_", " ")}</dd>
        </div>
        <QualityFacts session={session} />
      </dl>
      {session.status === "needs_review" && (
        <NeedsReview session={session} onIncluded={(s) => setSession(s)} />
      )}
      {session.status === "failed" && (
        <ErrorBox message={`Processing failed: ${session.error ?? "no reason was recorded"}`} />
      )}
      {LIVE.has(session.status) && (
        <p class="state loading" role="status">
          <span class="spinner" aria-hidden="true" /> The video is still being processed; this page updates by itself.
        </p>
      )}
      {VIEWABLE.has(session.status) && store && <SessionBody session={session} store={store} />}
      {VIEWABLE.has(session.status) && !store && stores.state !== "loading" && (
        <ErrorBox message={`The session's store “${session.store_id}” is not available.`} />
      )}
    </div>
  );
}

/** Statuses whose trajectory can be looked at: ready, and held for review (checked before an
 * administrator includes it; it is not in the dashboard or exports). */
const VIEWABLE = new Set(["ready", "needs_review"]);

function QualityFacts({ session }: { session: Session }) {
  const q = sessionQuality(session);
  if (!q) return null;
  return (
    <div data-testid="session-quality">
      <dt>Quality</dt>
      <dd>
        {q.score.toFixed(0)} / 100 · {fmtPct(q.localized_share)} of frames localized
        {q.mean_sigma_m != null && <> · mean ±{q.mean_sigma_m.toFixed(2)} m</>}
      </dd>
    </div>
  );
}

/** A session held out of analytics: why, and (for administrators) the button to include it. */
function NeedsReview({ session, onIncluded }: { session: Session; onIncluded: (s: Session) => void }) {
  const auth = useAuth();
  const [busy, setBusy] = useState(false);
  const [msg, setMsg] = useState<string | null>(null);
  async function include() {
    setBusy(true);
    setMsg(null);
    const r = await load(() =>
      api.POST("/api/sessions/{session_id}/include", { params: { path: { session_id: session.id } } }),
    );
    setBusy(false);
    if (r.state === "ok") onIncluded(r.data);
    else setMsg(r.state === "error" ? r.message : "This server cannot include sessions.");
  }
  return (
    <div class="state warning" role="alert" data-testid="needs-review">
      <p>
        <strong>Needs review:</strong> {reviewReason(session) ?? "this session's frames did not look like its store."} It is
        not counted in the dashboard or exports.
      </p>
      {can(auth, "setup") ? (
        <button type="button" class="primary" disabled={busy} onClick={include}>
          Include in analytics
        </button>
      ) : (
        <p class="muted small">An administrator can include it after checking the store.</p>
      )}
      {msg && <ErrorBox message={msg} />}
    </div>
  );
}

function zoneMap(store: Store): Map<number, Zone> {
  return new Map(store.zones.map((z) => [z.zone_index, z]));
}

function SessionBody({ session, store }: { session: Session; store: Store }) {
  const auth = useAuth();
  const [traj, retryTraj] = useLoad(
    () => load(() => api.GET("/api/sessions/{session_id}/trajectory", { params: { path: { session_id: session.id } } })),
    [session.id],
  );
  const [frames] = useLoad(() => calls.frames(session.id), [session.id]);
  const [i, setI] = useState(0);
  const [playing, setPlaying] = useState(false);

  useEffect(() => {
    if (!playing || traj.state !== "ok") return;
    const t = traj.data;
    const id = window.setInterval(() => {
      setI((k) => {
        if (k >= t.n - 1) {
          setPlaying(false);
          return k;
        }
        return k + 1;
      });
    }, 1000 / 8);
    return () => clearInterval(id);
  }, [playing, traj]);

  if (traj.state === "loading") return <Loading what="the trajectory" />;
  if (traj.state === "missing") return <Empty>This session has no trajectory yet.</Empty>;
  if (traj.state === "error") return <ErrorBox message={traj.message} retry={retryTraj} />;
  const t = traj.data;
  if (!t.n) return <Empty>The trajectory of this session is empty.</Empty>;
  const k = Math.min(i, t.n - 1);
  const zones = zoneMap(store);
  const zone = zones.get(t.zone_id[k]);
  const sigma = t.position_sigma_m[k];
  const conf = t.zone_confidence[k];
  // written by the localizer for frames that do not look like the store (zone -1, huge sigma)
  const unlocalized = t.zone_id[k] < 0 && (sigma == null || sigma >= UNLOCALIZED_SIGMA_M);

  return (
    <>
      <div class="session-grid">
        <Panel
          title="Trajectory over the floor plan"
          id="trajectory-panel"
          actions={
            <>
              {can(auth, "export") && session.status === "ready" && (
                <a class="button" href={`/api/sessions/${encodeURIComponent(session.id)}/trajectory.csv`} download>
                  Trajectory CSV
                </a>
              )}
              <SceneButton sessionId={session.id} />
            </>
          }
        >
          <FloorPlan
            store={store}
            path={{ x: t.x, y: t.y, sigma: t.position_sigma_m }}
            marker={{ x: t.x[k], y: t.y[k], u: t.u[k], v: t.v[k], sigma }}
            label={`Trajectory of session ${session.id} over the floor plan of ${store.name}; the cart is in ${zone?.name ?? "no zone"} at ${t.t[k].toFixed(1)} s`}
            testId="session-floorplan"
          />
          <div class="playback">
            <button
              type="button"
              class="primary"
              onClick={() => {
                if (k >= t.n - 1) setI(0);
                setPlaying((p) => !p);
              }}
              aria-label={playing ? "Pause playback" : "Play"}
            >
              {playing ? "❚❚ Pause" : "▶ Play"}
            </button>
            <input
              type="range"
              min={0}
              max={t.n - 1}
              value={k}
              onInput={(e) => {
                setPlaying(false);
                setI(Number(e.currentTarget.value));
              }}
              aria-label="Playback time"
              aria-valuetext={`${t.t[k].toFixed(1)} seconds, ${zone?.name ?? "no zone"}`}
              data-testid="time-slider"
            />
            <span class="time" data-testid="playback-time">
              {fmtDuration(t.t[k])} / {fmtDuration(t.t[t.n - 1])}
            </span>
          </div>
          <p class="muted small" data-testid="playback-facts">
            {unlocalized ? (
              <>
                <strong>Not localized</strong> (this frame does not look like the store) · position unknown
              </>
            ) : (
              <>
                Zone <strong>{zone?.name ?? "—"}</strong>
                {conf != null && <> (confidence {fmtPct(conf)})</>} · heading {t.heading_deg[k].toFixed(0)}° ·
                position ±{sigma != null ? `${sigma.toFixed(2)} m` : "unknown"}
              </>
            )}
            <span class="legend-sigma"> shaded circles: position uncertainty (1σ)</span>
          </p>
        </Panel>
        <Panel title="Camera view" id="camera-panel">
          <CameraFrame frames={frames.state === "ok" ? frames.data : null} state={frames.state} t={t} k={k} />
        </Panel>
      </div>
      <Panel title="Zone timeline" id="timeline-panel" wide>
        <ZoneTimeline t={t} zones={zones} k={k} onSeek={(j) => setI(j)} />
      </Panel>
      {can(auth, "view") && <SessionDwell session={session} />}
    </>
  );
}

function CameraFrame(props: { frames: Frame[] | null; state: string; t: Trajectory; k: number }) {
  const { frames, t, k } = props;
  const frame = useMemo(() => {
    if (!frames || !frames.length) return null;
    const target = t.t[k];
    let lo = 0,
      hi = frames.length - 1;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (frames[mid].t < target) lo = mid + 1;
      else hi = mid;
    }
    if (lo > 0 && Math.abs(frames[lo - 1].t - target) < Math.abs(frames[lo].t - target)) lo--;
    return frames[lo];
  }, [frames, t, k]);
  if (props.state === "loading") return <Loading what="camera frames" />;
  if (!frame)
    return (
      <Empty>
        No camera frames are stored for this session (frames are kept for localized videos, with faces blurred).
      </Empty>
    );
  return (
    <figure class="camera">
      <img src={frame.url} alt={`Camera frame ${frame.frame_index} at ${frame.t.toFixed(1)} s`} data-testid="camera-frame" />
      <figcaption class="muted small">
        Frame {frame.frame_index} · {frame.t.toFixed(1)} s
      </figcaption>
    </figure>
  );
}

function ZoneTimeline(props: { t: Trajectory; zones: Map<number, Zone>; k: number; onSeek(i: number): void }) {
  const { t, zones } = props;
  const ref = useRef<SVGSVGElement>(null);
  const total = Math.max(1e-6, t.t[t.n - 1] - t.t[0]);
  const segments = useMemo(() => {
    const out: { zone: number; start: number; end: number; i0: number }[] = [];
    for (let i = 0; i < t.n; i++) {
      const last = out[out.length - 1];
      const end = i + 1 < t.n ? t.t[i + 1] : t.t[i];
      if (last && last.zone === t.zone_id[i]) last.end = end;
      else out.push({ zone: t.zone_id[i], start: t.t[i], end, i0: i });
    }
    return out;
  }, [t]);
  const W = 1000;
  const x = (s: number) => ((s - t.t[0]) / total) * W;
  const seen = [...new Set(segments.map((s) => s.zone))];
  return (
    <div class="timeline" data-testid="zone-timeline">
      <svg
        ref={ref}
        viewBox={`0 0 ${W} 40`}
        preserveAspectRatio="none"
        role="img"
        aria-label={`Zone timeline: ${segments.length} stretches in ${seen.length} zones`}
        onClick={(e) => {
          const r = ref.current!.getBoundingClientRect();
          const target = t.t[0] + ((e.clientX - r.left) / r.width) * total;
          let j = 0;
          while (j < t.n - 1 && t.t[j] < target) j++;
          props.onSeek(j);
        }}
      >
        {segments.map((s, i) => {
          const z = zones.get(s.zone);
          return (
            <rect key={i} x={x(s.start)} y={4} width={Math.max(0.5, x(s.end) - x(s.start))} height={32} fill={z?.color ?? "#bbb"}>
              <title>
                {z?.name ?? `zone ${s.zone}`}: {(s.end - s.start).toFixed(1)} s
              </title>
            </rect>
          );
        })}
        <line x1={x(t.t[props.k])} x2={x(t.t[props.k])} y1={0} y2={40} class="cursor" />
      </svg>
      <ul class="zone-legend">
        {seen.map((id) => {
          const z = zones.get(id);
          return (
            <li key={id}>
              <span class="swatch" style={{ background: z?.color ?? "#bbb" }} /> {z?.name ?? `zone ${id}`}
            </li>
          );
        })}
      </ul>
    </div>
  );
}

function SessionDwell({ session }: { session: Session }) {
  const auth = useAuth();
  const [dwell, retry] = useLoad(
    () =>
      load(() =>
        api.GET("/api/analytics/dwell", {
          params: { query: { store_id: session.store_id, session_ids: [session.id], min_visit_s: 0 } },
        }),
      ),
    [session.id],
  );
  const rows = dwell.state === "ok" ? dwell.data.zones.filter((z) => z.total_s > 0) : [];
  return (
    <Panel
      title="Time per zone in this session"
      id="session-dwell"
      wide
      actions={
        can(auth, "export") && (
          <ExportLinks dataset="dwell" query={{ store_id: session.store_id, session_ids: [session.id], min_visit_s: 0 }} />
        )
      }
    >
      {dwell.state === "loading" && <Loading what="dwell" />}
      {dwell.state === "error" && <ErrorBox message={dwell.message} retry={retry} />}
      {dwell.state === "missing" && <Empty>Dwell analytics are not available on this server.</Empty>}
      {dwell.state === "ok" && rows.length === 0 && <Empty>No time in any zone was recorded for this session yet.</Empty>}
      {rows.length > 0 && (
        <div class="table-wrap">
          <table data-testid="session-dwell-table">
            <thead>
              <tr>
                <th scope="col">Zone</th>
                <th scope="col">Department</th>
                <th scope="col" class="num">Time</th>
                <th scope="col" class="num">Share</th>
                <th scope="col" class="num">Visits</th>
                <th scope="col" class="bar-col">
                  <span class="sr-only">Share bar</span>
                </th>
              </tr>
            </thead>
            <tbody>
              {rows
                .slice()
                .sort((a, b) => b.total_s - a.total_s)
                .map((z) => (
                  <tr key={z.zone_id}>
                    <td>
                      <span class="swatch" style={{ background: z.color }} /> {z.zone_name}
                    </td>
                    <td>{z.department}</td>
                    <td class="num">{fmtDuration(z.total_s)}</td>
                    <td class="num">{fmtPct(z.share_of_time)}</td>
                    <td class="num">{z.visits}</td>
                    <td class="bar-col">
                      <span class="hbar" style={{ width: `${Math.round(z.share_of_time * 100)}%` }} />
                    </td>
                  </tr>
                ))}
            </tbody>
          </table>
        </div>
      )}
    </Panel>
  );
}

function SceneButton({ sessionId }: { sessionId: string }) {
  const [state, setState] = useState<"idle" | "starting" | "missing" | "error">("idle");
  const [msg, setMsg] = useState("");
  async function open() {
    // open the tab synchronously (popup blockers), then point it at the scene
    const tab = window.open("", "_blank");
    setState("starting");
    const r = await calls.scene(sessionId);
    if (r.state === "ok") {
      setState("idle");
      const url = sceneUrl(r.data.url);
      if (tab) tab.location.href = url;
      else window.location.href = url;
      return;
    }
    tab?.close();
    if (r.state === "missing") setState("missing");
    else {
      setState("error");
      setMsg(r.state === "error" ? r.message : "");
    }
  }
  return (
    <span class="scene">
      <button type="button" onClick={open} disabled={state === "starting"} title="Shelves, zones, trajectory and camera frustums in 3D">
        {state === "starting" ? "Starting 3D view…" : "Open 3D view"}
      </button>
      {state === "missing" && <span class="muted small"> The 3D view is not available on this server.</span>}
      {state === "error" && <span class="error-text small"> {msg}</span>}
    </span>
  );
}

/** The viewer runs on the API's machine: a "localhost" URL means this page's host when viewed remotely. */
function sceneUrl(raw: string): string {
  try {
    const u = new URL(raw, window.location.href);
    const local = ["localhost", "127.0.0.1", "0.0.0.0"];
    if (local.includes(u.hostname) && !local.includes(window.location.hostname)) u.hostname = window.location.hostname;
    return u.toString();
  } catch {
    return raw;
  }
}
