// Store onboarding (issue 13): mapping videos -> pieces placed on the floor plan by the worker ->
// the admin checks them, corrects a piece (drag, turn, mirror, or two points), and accepts (labels +
// a trained model); the store's model versions are listed and switched here too.
import { useEffect, useRef, useState } from "preact/hooks";
import { api, csrfToken, errorText, load, type Job, type Schemas } from "../api/client";
import { can, useAuth } from "../auth";
import { useLoad } from "../stores";
import { FloorPlan, PX_PER_M, toScreen } from "../components/FloorPlan";
import { ModelVersions, NO_ACTIVE_MODEL } from "./ModelVersions";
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
  // placed stretches the labels leave out: the path moves against the camera's heading
  unlabelled_spans: Span[];
  // what an accept now would label, and the least training takes (the API refuses fewer)
  labelled_frames: number;
  label_fps: number;
  min_train_frames: number;
  // the store's zones no labelled frame lies in yet (the model would never learn them)
  zones_missing: string[];
  // the store's latest accept job: a reloaded page follows it
  accept_job: Job | null;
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

const METHOD_WORDS: Record<string, string> = {
  entrance: "search from the entrance",
  chain: "search after the previous piece",
  "chain-back": "search before the next piece",
  search: "search of the whole floor",
  points: "your points",
  moved: "your drag / turn",
};

function placedBy(pl: Record<string, unknown>, name: (id: string) => string): string {
  const m = String(pl.method ?? "");
  const words = METHOD_WORDS[m] ?? m;
  return typeof pl.chained_from === "string" ? `${words} (${name(pl.chained_from)})` : words;
}

// After the admin places a piece, the API searches the pieces of its run that hung on it again,
// chained from it (later ones and earlier ones): say which ones moved, so the admin looks at them.
function rechainedText(data: unknown, name: (id: string) => string): string {
  const ids = (data as { rechained?: string[] }).rechained ?? [];
  if (ids.length === 0) return "";
  return ` Placed from it by the search: ${ids.map(name).join(", ")}.`;
}

const FINAL = new Set(["succeeded", "failed", "cancelled"]);
const POLL_MS = 2000;

// A running job's bar: where it is waiting, or its stage and percent (the worker reports both).
function JobBar({ job, label }: { job: Job; label: string }) {
  const pct = Math.round(job.progress);
  const words =
    job.state === "queued"
      ? `waiting${job.queue_position ? ` (${job.queue_position} in line)` : ""}`
      : `${job.stage ?? "running"} ${pct} %`;
  return (
    <label class="bar-label" data-testid={`job-${job.id}`}>
      {words}
      <progress max={100} value={job.state === "queued" ? 0 : pct} aria-label={label} />
    </label>
  );
}

export function MappingPage({ id }: { id: string }) {
  const auth = useAuth();
  const admin = can(auth, "setup");
  const [store, reloadStore] = useLoad(() => load(() => api.GET("/api/stores/{store_id}", { params: { path: { store_id: id } } })), [id]);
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
  // jobs being watched (a video's map job, the accept job), polled until they end
  const [jobs, setJobs] = useState<Record<number, Job>>({});
  const [pollTick, setPollTick] = useState(0);
  const [modelsKey, setModelsKey] = useState(0);
  // a reloaded page picks up the store's latest accept job (its bar, or how it ended)
  useEffect(() => {
    if (!acceptJob && doc.state === "ok" && doc.data.accept_job) setAcceptJob(doc.data.accept_job);
  }, [doc]);
  const liveVideoJobs =
    videos.state === "ok"
      ? videos.data.filter((v) => (v.state === "queued" || v.state === "mapping") && v.job_id != null).map((v) => v.job_id as number)
      : [];
  const watched = [...liveVideoJobs, ...(acceptJob && !FINAL.has(acceptJob.state) ? [acceptJob.id] : [])];
  // a video that left "queued"/"mapping" has its pieces: load them. The one trigger: the video's
  // row says "mapped" a moment before its job says "succeeded", and once no video is live the
  // polling below stops, so waiting for the job could leave the pieces unloaded (seen in CI)
  const liveKey = liveVideoJobs.join(",");
  const wasLive = useRef("");
  useEffect(() => {
    const before = wasLive.current ? wasLive.current.split(",").map(Number) : [];
    if (before.some((j) => !liveVideoJobs.includes(j))) reloadDoc();
    wasLive.current = liveKey;
  }, [liveKey]);
  useEffect(() => {
    if (!watched.length) return;
    let alive = true;
    const timer = window.setTimeout(async () => {
      const got = await Promise.all(
        watched.map((j) =>
          api
            .GET("/api/jobs/{job_id}", { params: { path: { job_id: j } } })
            .then((r) => r.data ?? null)
            .catch(() => null),
        ),
      );
      if (!alive) return;
      const next: Record<number, Job> = {};
      for (const g of got) if (g) next[g.id] = g;
      setJobs((prev) => ({ ...prev, ...next }));
      const acc = acceptJob ? next[acceptJob.id] : undefined;
      if (acc) {
        setAcceptJob(acc);
        if (acc.state === "succeeded") {
          setMsg({ error: false, text: `Job ${acc.id} wrote the labels and trained a model: see Model versions.` });
        } else if (FINAL.has(acc.state)) {
          setMsg({ error: true, text: `Job ${acc.id} ${acc.state}: ${acc.error ?? "no model was trained"}.` });
        }
        if (FINAL.has(acc.state)) {
          reloadStore();
          setModelsKey((k) => k + 1);
        }
      }
      // its state: queued, mapping, mapped or failed (the pieces load once it is not live, above)
      if (liveVideoJobs.length) reloadVideos();
      setPollTick((k) => k + 1);
    }, POLL_MS);
    return () => {
      alive = false;
      window.clearTimeout(timer);
    };
  }, [watched.join(","), pollTick]);
  // a drag of the selected piece: where it started (client px, SVG units per px) and how far (m)
  const drag = useRef<{ x: number; y: number; unitsPerPx: number; moved: boolean } | null>(null);
  const [offset, setOffset] = useState<[number, number]>([0, 0]);
  const swallowClick = useRef(false);

  if (store.state === "loading") return <Loading what="store" />;
  if (store.state !== "ok") return <ErrorBox message={store.state === "error" ? store.message : `No store ${id}.`} />;
  const s = store.data;
  const pieces = doc.state === "ok" ? doc.data.pieces : [];
  const sel = pieces.find((p) => p.id === selected) ?? null;
  // pieces placed now (the admin's points and drags included), not when the map job ended
  const placedText = (v: MappingVideo) => {
    const mine = pieces.filter((p) => p.mapping_video_id === v.id);
    if (mine.length) return `${mine.filter((p) => p.status === "placed").length} of ${mine.length}`;
    return v.summary ? `${String(v.summary.placed)} of ${String(v.summary.pieces)}` : "–";
  };
  const enoughLabels = doc.state === "ok" && doc.data.labelled_frames >= doc.data.min_train_frames;
  // a run is a mapping video: the owner knows it by the file they uploaded, not by its id
  const videoName = (runId: string) =>
    (videos.state === "ok" ? videos.data.find((v) => v.id === runId)?.original_name : undefined) ?? runId;
  const pieceName = (p: Piece) => {
    const run = p.mapping_video_id;
    return p.id.startsWith(`${run}.`) ? `${videoName(run)} #${p.id.slice(run.length + 1)}` : p.id;
  };
  const nameOf = (pieceId: string) => {
    const p = pieces.find((q) => q.id === pieceId);
    return p ? pieceName(p) : pieceId;
  };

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

  async function nudge(body: { dx?: number; dy?: number; rotate_deg?: number; mirror?: boolean }, what: string) {
    if (!sel) return;
    setBusy(true);
    const r = await api.POST("/api/stores/{store_id}/mapping/pieces/{piece_id}/transform", {
      params: { path: { store_id: id, piece_id: sel.id } },
      body: { dx: 0, dy: 0, rotate_deg: 0, mirror: false, ...body },
    });
    setBusy(false);
    setOffset([0, 0]);
    if (r.error) setMsg({ error: true, text: errorText(r.error, r.response.status) });
    else {
      const pl = (r.data as { placement?: { blocked_frac?: number | null; residual_m?: number | null; scan_m?: number | null } }).placement ?? {};
      const off = typeof pl.blocked_frac === "number" ? `${(100 * pl.blocked_frac).toFixed(0)} %` : "–";
      const res = typeof pl.residual_m === "number" ? `; residual to your points ${num(pl.residual_m)} m` : "";
      const scan = typeof pl.scan_m === "number" ? `, depth ${num(pl.scan_m)} m from the shelves` : "";
      setMsg({ error: false, text: `Piece ${pieceName(sel)} ${what}: ${off} of its keyframes off free space${scan}${res}.${rechainedText(r.data, nameOf)}` });
      reloadDoc();
    }
  }

  function dragStart(e: PointerEvent) {
    if (!admin || !sel || busy) return;
    const el = e.currentTarget as SVGPolylineElement;
    const ctm = el.ownerSVGElement?.getScreenCTM();
    if (!ctm) return;
    swallowClick.current = false;
    el.setPointerCapture(e.pointerId);
    drag.current = { x: e.clientX, y: e.clientY, unitsPerPx: 1 / ctm.a, moved: false };
    e.preventDefault();
  }

  function dragMove(e: PointerEvent) {
    const d = drag.current;
    if (!d) return;
    const dx = ((e.clientX - d.x) * d.unitsPerPx) / PX_PER_M;
    const dy = (-(e.clientY - d.y) * d.unitsPerPx) / PX_PER_M; // screen y grows down, plan y up
    if (Math.abs(e.clientX - d.x) + Math.abs(e.clientY - d.y) > 3) d.moved = true;
    setOffset([dx, dy]);
  }

  function dragEnd() {
    const d = drag.current;
    drag.current = null;
    if (!d?.moved) {
      setOffset([0, 0]);
      return;
    }
    swallowClick.current = true; // the click that ends a drag is not a point
    const [dx, dy] = offset;
    void nudge({ dx: Math.round(dx * 100) / 100, dy: Math.round(dy * 100) / 100 }, `moved by ${dx.toFixed(2)}, ${dy.toFixed(2)} m`);
  }

  async function onPoint(x: number, y: number) {
    if (swallowClick.current) {
      swallowClick.current = false;
      return;
    }
    if (!sel) return;
    const next = [...clicks, [x, y] as [number, number]];
    if (next.length < 2) {
      setClicks(next);
      return;
    }
    setClicks([]);
    setBusy(true);
    const r = await api.POST("/api/stores/{store_id}/mapping/pieces/{piece_id}/points", {
      params: { path: { store_id: id, piece_id: sel.id } },
      body: { pairs: [[sel.frames[0], next[0][0], next[0][1]], [sel.frames[sel.frames.length - 1], next[1][0], next[1][1]]] },
    });
    setBusy(false);
    if (r.error) setMsg({ error: true, text: errorText(r.error, r.response.status) });
    else {
      const data = r.data as {
        placement?: { residual_m?: number; settled?: { turn_deg: number; shift_m: number } | null };
        candidate?: { misfit?: boolean };
        message?: string;
      };
      if (data.candidate?.misfit) {
        // the piece's own path does not fit the points: nothing was placed or chained
        setMsg({ error: true, text: `Piece ${pieceName(sel)} not placed: ${data.message ?? "the points do not fit its path"}.` });
      } else {
        // the plan's shelves set the fine pose the points cannot tell (backend.domain.planfit.settle_points)
        const st = data.placement?.settled;
        const settled = st ? ` The shelves on the plan turned it ${num(st.turn_deg)}° and moved it ${num(st.shift_m)} m from your points' fit.` : "";
        setMsg({ error: false, text: `Piece ${pieceName(sel)} placed from your points; residual ${num(data.placement?.residual_m)} m.${settled}${rechainedText(r.data, nameOf)}` });
      }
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
        {s.has_model ? "This store has an active localization model." : NO_ACTIVE_MODEL}{" "}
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
              <tr><th>Video</th><th>State</th><th>Depth frames</th><th>Pieces placed</th><th>Fits the plan</th><th>Error</th></tr>
            </thead>
            <tbody>
              {videos.data.map((v) => (
                <tr key={v.id}>
                  <td>{v.original_name}</td>
                  <td data-testid={`mapping-state-${v.id}`}>
                    <StatusBadge status={v.state} />
                    {v.job_id != null && jobs[v.job_id] && liveVideoJobs.includes(v.job_id) && (
                      <JobBar job={jobs[v.job_id]} label={`mapping of ${v.original_name}`} />
                    )}
                  </td>
                  <td>{v.depth_frames}</td>
                  <td data-testid={`placed-${v.id}`}>{placedText(v)}</td>
                  <td data-testid={`plan-fit-${v.id}`}>{typeof v.summary?.plan_fit === "number" ? `${(100 * v.summary.plan_fit).toFixed(0)} %` : "–"}</td>
                  <td>{v.error ?? (typeof v.summary?.warning === "string" ? v.summary.warning : "")}</td>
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
                class={admin && p.id === selected ? "piece movable" : "piece"}
                transform={p.id === selected && (offset[0] || offset[1]) ? `translate(${offset[0] * PX_PER_M},${-offset[1] * PX_PER_M})` : undefined}
                onPointerDown={p.id === selected ? dragStart : undefined}
                onPointerMove={p.id === selected ? dragMove : undefined}
                onPointerUp={p.id === selected ? dragEnd : undefined}
                onPointerCancel={p.id === selected ? () => { drag.current = null; setOffset([0, 0]); } : undefined}
                points={p.path.map(([x, y]) => toScreen(s, x, y).join(",")).join(" ")}
                fill="none"
                stroke={p.status === "placed" ? (p.id === selected ? "#0072b2" : "#009e73") : "#e69f00"}
                stroke-width={p.id === selected ? 5 : 3}
                stroke-dasharray={p.status === "placed" ? undefined : "6 4"}
              >
                <title>{pieceName(p)}: {p.status}</title>
              </polyline>
            ) : null,
          )}
          {clicks.map(([x, y], i) => (
            <circle key={i} cx={toScreen(s, x, y)[0]} cy={toScreen(s, x, y)[1]} r={5} fill="#d55e00" />
          ))}
        </FloorPlan>
        {sel && admin && (
          <div data-testid="piece-tools">
            <p class="muted small">
              Correcting {pieceName(sel)}: drag it on the plan, turn or mirror it about its middle, or click where its first keyframe
              ({fmtNum(sel.span_s[0], 1)} s) was, then its last ({fmtNum(sel.span_s[1], 1)} s).
            </p>
            <p class="row" role="toolbar" aria-label={`Turn or mirror ${pieceName(sel)}`}>
              {([-90, -5, 5, 90] as const).map((deg) => (
                <button
                  key={deg}
                  type="button"
                  disabled={busy || !(sel.placement ?? sel.candidate)}
                  aria-label={`Turn ${Math.abs(deg)}° ${deg > 0 ? "counter-clockwise" : "clockwise"}`}
                  onClick={() => nudge({ rotate_deg: deg }, `turned ${deg > 0 ? "+" : ""}${deg}°`)}
                >
                  {deg > 0 ? "⟲" : "⟳"} {Math.abs(deg)}°
                </button>
              ))}
              <button type="button" disabled={busy || !(sel.placement ?? sel.candidate)} onClick={() => nudge({ mirror: true }, "mirrored")}>
                Mirror
              </button>
              {busy && (
                <span class="muted" role="status" data-testid="piece-saving">
                  Placing {pieceName(sel)} and searching its neighbours again…
                </span>
              )}
            </p>
          </div>
        )}
        {pieces.length > 0 && (
          <table data-testid="pieces">
            <thead>
              <tr><th>Piece</th><th>Video time</th><th>Keyframes</th><th>Status</th><th>Placed by</th><th>Off free space</th><th>Depth vs shelves (m)</th><th>Margin</th><th>Residual (m)</th><th></th></tr>
            </thead>
            <tbody>
              {pieces.map((p) => {
                const pl = (p.placement ?? p.candidate ?? {}) as Record<string, unknown>;
                return (
                  <tr key={p.id} aria-selected={p.id === selected} data-testid={`row-${p.id}`}>
                    <td title={p.id}>{pieceName(p)}</td>
                    <td>{fmtNum(p.span_s[0], 1)}–{fmtNum(p.span_s[1], 1)} s</td>
                    <td>{p.keyframes}</td>
                    <td><StatusBadge status={p.status.replace(" ", "_")} /></td>
                    <td data-testid={`method-${p.id}`}>{p.placement ? placedBy(p.placement as Record<string, unknown>, nameOf) : "–"}</td>
                    <td data-testid={`blocked-${p.id}`}>{typeof pl.blocked_frac === "number" ? `${(100 * pl.blocked_frac).toFixed(0)} %` : "–"}</td>
                    <td>{num(pl.scan_m)}</td>
                    <td>{pl.margin === "inf" ? "unique" : num(pl.margin)}</td>
                    <td data-testid={`residual-${p.id}`}>{num(pl.residual_m)}{pl.misfit === true && !p.placement ? " (points do not fit)" : ""}</td>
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
      <ModelVersions key={modelsKey} storeId={id} admin={admin} onChange={reloadStore} />
      {doc.state === "ok" && doc.data.unplaced_spans.length > 0 && (
        <Panel title="Stretches not placed (re-record these)">
          <ul data-testid="unplaced">
            {doc.data.unplaced_spans.map((sp, i) => (
              <li key={i}>{videoName(sp.run_id)}: {fmtNum(sp.start_s, 1)}–{fmtNum(sp.end_s, 1)} s, {sp.reason}</li>
            ))}
          </ul>
        </Panel>
      )}
      {doc.state === "ok" && doc.data.unlabelled_spans.length > 0 && (
        <Panel title="Stretches placed but not labelled">
          <p class="muted">
            Structure from Motion gave these stretches a path that runs against where the camera
            looks, which a cart does not do: the accept leaves their keyframes out (frames there are
            bridged from the pieces on either side when the gap is short). Moving the piece does not
            help; re-recording the stretch does.
          </p>
          <ul data-testid="unlabelled">
            {doc.data.unlabelled_spans.map((sp, i) => (
              <li key={i}>{videoName(sp.run_id)}: {fmtNum(sp.start_s, 1)}–{fmtNum(sp.end_s, 1)} s</li>
            ))}
          </ul>
        </Panel>
      )}
      {admin && (
        <p>
          <button type="button" onClick={accept} disabled={!enoughLabels} data-testid="accept">
            Accept and train a model
          </button>{" "}
          {doc.state === "ok" && pieces.length > 0 && (
            <span class={enoughLabels ? "muted" : "error"} data-testid="labelled-frames">
              {`The placed pieces label ${doc.data.labelled_frames} frames (${doc.data.label_fps} per second of placed video)`}
              {enoughLabels
                ? "."
                : `; training needs at least ${doc.data.min_train_frames}: place more pieces (Correct a waiting one, then click where its first and last keyframes were) or upload more mapping video.`}
            </span>
          )}{" "}
          {doc.state === "ok" && doc.data.zones_missing.length > 0 && (
            <span class="warning-text" data-testid="zones-missing">
              {`No labelled frame in ${doc.data.zones_missing.length === 1 ? "zone" : `${doc.data.zones_missing.length} zones`} yet: ${doc.data.zones_missing.join(", ")}. A model cannot learn where they are: record a mapping video through them, or place the pieces that pass them.`}
            </span>
          )}{" "}
          {acceptJob && (
            <span class="muted" data-testid="accept-job">
              job {acceptJob.id}: {acceptJob.state}
            </span>
          )}
          {acceptJob && !FINAL.has(acceptJob.state) && <JobBar job={acceptJob} label="labels and training" />}
        </p>
      )}
    </div>
  );
}
