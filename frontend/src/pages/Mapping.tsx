// Store onboarding (issue 13): mapping videos -> pieces placed on the floor plan by the worker ->
// the admin checks them, corrects a piece with two points, and accepts (labels + a trained model).
import { useState } from "preact/hooks";
import { api, csrfToken, errorText, load, type Job, type Schemas } from "../api/client";
import { can, useAuth } from "../auth";
import { useLoad } from "../stores";
import { FloorPlan, toScreen } from "../components/FloorPlan";
import { Empty, ErrorBox, Link, Loading, Panel, StatusBadge, fmtNum } from "../components/ui";

type MappingVideo = Schemas["MappingVideoOut"];
interface Piece {
  id: string;
  mapping_video_id: string;
  status: string;
  span_s: [number, number];
  frames: number[];
  keyframes: number;
  checks: Record<string, unknown>;
  placement: Record<string, unknown> | null;
  candidate: Record<string, unknown> | null;
  path: [number, number][] | null;
}
interface Span {
  run_id: string;
  start_s: number;
  end_s: number;
  reason: string;
}
interface MappingDoc {
  pieces: Piece[];
  unplaced_spans: Span[];
}

async function postFile(url: string, file: File): Promise<unknown> {
  const body = new FormData();
  body.append("file", file);
  const r = await fetch(url, {
    method: "POST",
    body,
    credentials: "same-origin",
    headers: { "X-CSRF-Token": csrfToken() },
  });
  const data = await r.json().catch(() => null);
  if (!r.ok) throw new Error(errorText(data, r.status));
  return data;
}

function num(v: unknown, digits = 2): string {
  return typeof v === "number" ? v.toFixed(digits) : "–";
}

export function MappingPage({ id }: { id: string }) {
  const auth = useAuth();
  const admin = can(auth, "setup");
  const [store] = useLoad(() => load(() => api.GET("/api/stores/{store_id}", { params: { path: { store_id: id } } })), [id]);
  const [videos, reloadVideos] = useLoad(
    () => load(() => api.GET("/api/stores/{store_id}/mapping-videos", { params: { path: { store_id: id } } })),
    [id],
  );
  const [doc, reloadDoc] = useLoad(
    () =>
      load(() => api.GET("/api/stores/{store_id}/mapping", { params: { path: { store_id: id } } })) as Promise<
        { state: "ok"; data: MappingDoc } | { state: "loading" } | { state: "missing" } | { state: "error"; message: string }
      >,
    [id],
  );
  const [selected, setSelected] = useState<string | null>(null);
  const [clicks, setClicks] = useState<[number, number][]>([]);
  const [msg, setMsg] = useState<{ error: boolean; text: string } | null>(null);
  const [video, setVideo] = useState<File | null>(null);
  const [depth, setDepth] = useState<File | null>(null);
  const [busy, setBusy] = useState(false);
  const [acceptJob, setAcceptJob] = useState<Job | null>(null);

  if (store.state === "loading") return <Loading what="store" />;
  if (store.state !== "ok") return <ErrorBox message={store.state === "error" ? store.message : `No store ${id}.`} />;
  const s = store.data;
  const pieces = doc.state === "ok" ? doc.data.pieces : [];
  const sel = pieces.find((p) => p.id === selected) ?? null;

  async function upload(e: Event) {
    e.preventDefault();
    if (!video) return;
    setBusy(true);
    setMsg(null);
    try {
      const mv = (await postFile(`/api/stores/${encodeURIComponent(id)}/mapping-videos`, video)) as MappingVideo;
      if (depth) await postFile(`/api/stores/${encodeURIComponent(id)}/mapping-videos/${mv.id}/depth`, depth);
      const r = await api.POST("/api/stores/{store_id}/mapping-videos/{video_id}/map", {
        params: { path: { store_id: id, video_id: mv.id } },
      });
      if (r.error) throw new Error(errorText(r.error, r.response.status));
      setMsg({ error: false, text: `${mv.original_name} uploaded; map job ${r.data.id} queued.` });
      reloadVideos();
    } catch (err) {
      setMsg({ error: true, text: (err as Error).message });
    } finally {
      setBusy(false);
    }
  }

  async function onPoint(x: number, y: number) {
    if (!sel) return;
    const next = [...clicks, [x, y] as [number, number]];
    if (next.length < 2) {
      setClicks(next);
      return;
    }
    setClicks([]);
    const r = await api.POST("/api/stores/{store_id}/mapping/pieces/{piece_id}/points", {
      params: { path: { store_id: id, piece_id: sel.id } },
      body: { pairs: [[sel.frames[0], next[0][0], next[0][1]], [sel.frames[sel.frames.length - 1], next[1][0], next[1][1]]] },
    });
    if (r.error) setMsg({ error: true, text: errorText(r.error, r.response.status) });
    else {
      const res = (r.data as { placement?: { residual_m?: number } }).placement?.residual_m;
      setMsg({ error: false, text: `Piece ${sel.id} placed from your points; residual ${num(res)} m.` });
      reloadDoc();
    }
  }

  async function accept() {
    const r = await api.POST("/api/stores/{store_id}/mapping/accept", { params: { path: { store_id: id } } });
    if (r.error) setMsg({ error: true, text: errorText(r.error, r.response.status) });
    else {
      setAcceptJob(r.data);
      setMsg({ error: false, text: `Accepted: job ${r.data.id} writes the labels and trains a model.` });
    }
  }

  return (
    <div class="page" data-testid="mapping-page">
      <h1>Onboard {s.name}</h1>
      <p class="muted">
        {s.has_model ? "This store has an active localization model." : "This store has no localization model yet: shopper uploads are refused until one is trained."}{" "}
        Record mapping videos from the entrance through every aisle (10 fps, with the depth stream), upload them here, check where
        each piece lands on the plan, correct any with two points, then accept. <Link href="/stores">All stores</Link>
      </p>
      {msg && <p class={msg.error ? "error" : "ok"} role="status">{msg.text}</p>}
      {admin && (
        <Panel title="Add a mapping video">
          <form onSubmit={upload} class="row">
            <label>
              Video <input type="file" accept="video/*" data-testid="mapping-video-file" onChange={(e) => setVideo((e.currentTarget as HTMLInputElement).files?.[0] ?? null)} />
            </label>
            <label>
              Depth frames (ZIP of 16-bit PNGs, optional){" "}
              <input type="file" accept=".zip" data-testid="mapping-depth-file" onChange={(e) => setDepth((e.currentTarget as HTMLInputElement).files?.[0] ?? null)} />
            </label>
            <button type="submit" disabled={!video || busy}>
              {busy ? "Uploading…" : "Upload and map"}
            </button>
          </form>
        </Panel>
      )}
      <Panel title="Mapping videos" actions={<button type="button" onClick={() => { reloadVideos(); reloadDoc(); }}>Refresh</button>}>
        {videos.state === "loading" && <Loading what="mapping videos" />}
        {videos.state === "error" && <ErrorBox message={videos.message} />}
        {videos.state === "ok" && !videos.data.length && <Empty>No mapping video yet.</Empty>}
        {videos.state === "ok" && videos.data.length > 0 && (
          <table data-testid="mapping-videos">
            <thead>
              <tr><th>Video</th><th>State</th><th>Depth frames</th><th>Pieces placed</th><th>Error</th></tr>
            </thead>
            <tbody>
              {videos.data.map((v) => (
                <tr key={v.id}>
                  <td>{v.original_name}</td>
                  <td><StatusBadge status={v.state} /></td>
                  <td>{v.depth_frames}</td>
                  <td>{v.summary ? `${String(v.summary.placed)} of ${String(v.summary.pieces)}` : "–"}</td>
                  <td>{v.error ?? ""}</td>
                </tr>
              ))}
            </tbody>
          </table>
        )}
      </Panel>
      <Panel title="Pieces on the floor plan" wide>
        {doc.state === "ok" && !pieces.length && <Empty>No mapped piece yet.</Empty>}
        <FloorPlan store={s} label={`Mapped pieces over the plan of ${s.name}`} zoneOpacity={0.12} onPoint={admin && sel ? onPoint : undefined} testId="mapping-plan">
          {pieces.map((p) =>
            p.path ? (
              <polyline
                key={p.id}
                data-testid={`piece-${p.id}`}
                points={p.path.map(([x, y]) => toScreen(s, x, y).join(",")).join(" ")}
                fill="none"
                stroke={p.status === "placed" ? (p.id === selected ? "#0072b2" : "#009e73") : "#e69f00"}
                stroke-width={p.id === selected ? 5 : 3}
                stroke-dasharray={p.status === "placed" ? undefined : "6 4"}
              >
                <title>{p.id}: {p.status}</title>
              </polyline>
            ) : null,
          )}
          {clicks.map(([x, y], i) => (
            <circle key={i} cx={toScreen(s, x, y)[0]} cy={toScreen(s, x, y)[1]} r={5} fill="#d55e00" />
          ))}
        </FloorPlan>
        {sel && admin && (
          <p class="muted small">
            Correcting {sel.id}: click where its first keyframe ({fmtNum(sel.span_s[0], 1)} s) was, then its last ({fmtNum(sel.span_s[1], 1)} s).
          </p>
        )}
        {pieces.length > 0 && (
          <table data-testid="pieces">
            <thead>
              <tr><th>Piece</th><th>Video time</th><th>Keyframes</th><th>Status</th><th>Off free space</th><th>Depth vs shelves (m)</th><th>Margin</th><th>Residual (m)</th><th></th></tr>
            </thead>
            <tbody>
              {pieces.map((p) => {
                const pl = (p.placement ?? p.candidate ?? {}) as Record<string, unknown>;
                return (
                  <tr key={p.id} aria-selected={p.id === selected}>
                    <td>{p.id}</td>
                    <td>{fmtNum(p.span_s[0], 1)}–{fmtNum(p.span_s[1], 1)} s</td>
                    <td>{p.keyframes}</td>
                    <td><StatusBadge status={p.status.replace(" ", "_")} /></td>
                    <td>{typeof pl.blocked_frac === "number" ? `${(100 * pl.blocked_frac).toFixed(0)} %` : "–"}</td>
                    <td>{num(pl.scan_m)}</td>
                    <td>{pl.margin === "inf" ? "unique" : num(pl.margin)}</td>
                    <td>{num(pl.residual_m)}</td>
                    <td>
                      {admin && (
                        <button type="button" onClick={() => { setSelected(p.id === selected ? null : p.id); setClicks([]); }}>
                          {p.id === selected ? "Done" : "Correct"}
                        </button>
                      )}
                    </td>
                  </tr>
                );
              })}
            </tbody>
          </table>
        )}
      </Panel>
      {doc.state === "ok" && doc.data.unplaced_spans.length > 0 && (
        <Panel title="Stretches not placed (re-record these)">
          <ul data-testid="unplaced">
            {doc.data.unplaced_spans.map((sp, i) => (
              <li key={i}>{sp.run_id}: {fmtNum(sp.start_s, 1)}–{fmtNum(sp.end_s, 1)} s, {sp.reason}</li>
            ))}
          </ul>
        </Panel>
      )}
      {admin && (
        <p>
          <button type="button" onClick={accept} disabled={!pieces.some((p) => p.status === "placed")} data-testid="accept">
            Accept and train a model
          </button>{" "}
          {acceptJob && <span class="muted">job {acceptJob.id}: {acceptJob.state}</span>}
        </p>
      )}
    </div>
  );
}
