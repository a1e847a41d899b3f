import { useEffect, useRef, useState } from "preact/hooks";
import { api, errorText, type Job, type Store } from "../api/client";
import { uploadVideo } from "../api/upload";
import { can, useAuth } from "../auth";
import { useStores } from "../stores";
import { Empty, ErrorBox, Link, Loading, Panel, StatusBadge, fmtDate, fmtMB } from "../components/ui";

type Phase = "waiting" | "uploading" | "retrying" | "processing" | "done" | "failed";

interface Item {
  key: string;
  file: File;
  phase: Phase;
  loaded: number;
  total: number;
  note: string;
  job: Job | null;
  sessionId: string | null;
  duplicate: boolean;
  /** why nothing new was queued (the server's words), kept while the old job is followed */
  explain?: string | null;
}

const STORE_KEY = "egocart.upload.store";
const TERMINAL = new Set(["succeeded", "failed", "cancelled"]);
const STAGE_WORDS: Record<string, string> = {
  queued: "Waiting for a worker",
  starting: "Starting",
  probe: "Reading the video",
  decode: "Decoding frames",
  infer: "Locating the cart in each frame",
  smooth: "Smoothing the path over the store map",
  frames: "Saving playback frames",
  write: "Saving the trajectory",
  done: "Finishing",
};

function wait(s: number): string {
  if (s < 60) return `about ${Math.max(5, Math.round(s / 5) * 5)} s`;
  return `about ${Math.round(s / 60)} min`;
}

function stageText(job: Job): string {
  if (job.state === "queued") {
    const where = job.queue_position == null ? "" : job.queue_position === 1 ? " · next in line" : ` · number ${job.queue_position} in line`;
    const eta = job.estimate_s != null ? ` · done in ${wait(job.estimate_s)} (from recent jobs)` : "";
    return STAGE_WORDS.queued + where + eta;
  }
  if (job.state === "running" && job.estimate_s != null) {
    return `${job.stage ? (STAGE_WORDS[job.stage] ?? job.stage.replace(/_/g, " ")) : "Processing"} · ${wait(job.estimate_s)} left`;
  }
  if (!job.stage) return job.state === "running" ? "Processing" : job.state;
  return STAGE_WORDS[job.stage] ?? job.stage.replace(/_/g, " ");
}

const mb = (n: number): string => fmtMB(n);

export function UploadPage() {
  const stores = useStores();
  const auth = useAuth();
  // staff upload for the same store day after day: remember the last choice
  const [chosen, setChosenState] = useState(() => localStorage.getItem(STORE_KEY) ?? "");
  const setChosen = (id: string) => {
    localStorage.setItem(STORE_KEY, id);
    setChosenState(id);
  };
  const [recordedAt, setRecordedAt] = useState("");
  const [items, setItems] = useState<Item[]>([]);
  const [dragging, setDragging] = useState(false);
  const inputRef = useRef<HTMLInputElement>(null);

  // the first store until the user picks one (never "no store" once stores are loaded)
  const known = stores.state === "ok" && stores.data.some((s) => s.id === chosen);
  const storeId = known ? chosen : stores.state === "ok" && stores.data.length ? stores.data[0].id : "";

  const patch = (key: string, p: Partial<Item>) =>
    setItems((xs) => xs.map((x) => (x.key === key ? { ...x, ...p } : x)));

  async function watch(key: string, jobId: number) {
    for (;;) {
      try {
        const r = await api.GET("/api/jobs/{job_id}", { params: { path: { job_id: jobId } } });
        if (r.data) {
          const job = r.data;
          if (TERMINAL.has(job.state)) {
            patch(key, {
              job,
              sessionId: job.session_id,
              phase: job.state === "succeeded" ? "done" : "failed",
              note:
                job.state === "succeeded"
                  ? "The session is ready."
                  : job.state === "cancelled"
                    ? "The job was cancelled."
                    : `Processing failed: ${job.error ?? "no reason given"}`,
            });
            return;
          }
          patch(key, { job, phase: "processing", note: stageText(job) });
        } else if (r.response.status === 404) {
          patch(key, { phase: "failed", note: "The job disappeared from the server." });
          return;
        }
      } catch {
        patch(key, { note: "Lost contact with the server; still trying…" });
      }
      await new Promise((res) => setTimeout(res, 1000));
    }
  }

  async function start(item: Item, store: string, when: string) {
    patch(item.key, { phase: "uploading", note: "Uploading" });
    try {
      const out = await uploadVideo(
        { file: item.file, storeId: store, recordedAt: when ? new Date(when + "Z").toISOString() : undefined },
        {
          onProgress: (loaded, total) => patch(item.key, { loaded, total, phase: "uploading", note: "Uploading" }),
          onRetry: (n, d, why) =>
            patch(item.key, { phase: "retrying", loaded: 0, note: `${why}; retry ${n} in ${d} s (the server keeps one copy)` }),
        },
      );
      const dup = !out.created;
      patch(item.key, {
        loaded: item.file.size,
        total: item.file.size,
        duplicate: dup,
        explain: out.note ?? null,
        sessionId: out.session_id,
        job: out.job,
      });
      if (out.job && !TERMINAL.has(out.job.state)) {
        patch(item.key, { phase: "processing", note: dup ? "Already uploaded; following its job" : stageText(out.job) });
        await watch(item.key, out.job.id);
      } else if (out.job) {
        patch(item.key, { phase: "processing" });
        await watch(item.key, out.job.id);
      } else {
        patch(item.key, { phase: "done", note: dup ? "This video was uploaded before." : "Uploaded." });
      }
    } catch (e) {
      patch(item.key, { phase: "failed", note: `Upload failed: ${errorText(e)}` });
    }
  }

  function addFiles(files: FileList | File[]) {
    if (!storeId) return;
    const isVideo = (f: File) => f.type.startsWith("video/") || /\.(mp4|webm|mov|mkv|avi)$/i.test(f.name);
    const when = recordedAt;
    const news: Item[] = Array.from(files).map((file, i) => ({
      key: `${Date.now()}-${i}-${file.name}`,
      file,
      phase: isVideo(file) ? "waiting" : "failed",
      loaded: 0,
      total: file.size,
      note: isVideo(file) ? "Waiting" : "This is not a video file (MP4, WebM, MOV or MKV); it was not uploaded.",
      job: null,
      sessionId: null,
      duplicate: false,
    }));
    setItems((xs) => [...news, ...xs]);
    // one upload at a time keeps the bandwidth for the file in front
    (async () => {
      for (const it of news) if (it.phase === "waiting") await start(it, storeId, when);
    })();
  }

  if (!can(auth, "upload")) return <ErrorBox message="Your account may not upload videos." />;
  if (stores.state === "loading") return <Loading what="stores" />;
  if (stores.state === "error") return <ErrorBox message={stores.message} />;
  const storeList: Store[] = stores.state === "ok" ? stores.data : [];
  if (!storeList.length) return <Empty>No store is set up yet. Create one under Stores first.</Empty>;

  return (
    <div class="page">
      <h1>Upload cart videos</h1>
      <Panel title="New upload" wide>
        <div class="form-row">
          <label>
            Store
            <select value={storeId} onChange={(e) => setChosen(e.currentTarget.value)} data-testid="upload-store">
              {storeList.map((s) => (
                <option value={s.id} key={s.id}>
                  {s.name}
                </option>
              ))}
            </select>
          </label>
          <label>
            Recorded at (UTC, optional)
            <input
              type="datetime-local"
              value={recordedAt}
              onInput={(e) => setRecordedAt(e.currentTarget.value)}
              data-testid="upload-recorded-at"
            />
          </label>
        </div>
        <div
          class={dragging ? "dropzone over" : "dropzone"}
          data-testid="dropzone"
          onDragOver={(e) => {
            e.preventDefault();
            setDragging(true);
          }}
          onDragLeave={() => setDragging(false)}
          onDrop={(e) => {
            e.preventDefault();
            setDragging(false);
            if (e.dataTransfer?.files) addFiles(e.dataTransfer.files);
          }}
        >
          <p>
            <strong>Drop one or more videos here</strong>
            <br />
            MP4, WebM, MOV or MKV from the cart camera
          </p>
          <button type="button" class="primary" onClick={() => inputRef.current?.click()}>
            Choose files…
          </button>
          <input
            ref={inputRef}
            type="file"
            accept="video/*,.mp4,.webm,.mov,.mkv"
            multiple
            hidden
            data-testid="file-input"
            onChange={(e) => {
              const fs = e.currentTarget.files;
              if (fs) addFiles(fs);
              e.currentTarget.value = "";
            }}
          />
        </div>
      </Panel>
      {items.length > 0 && (
        <Panel title="This visit's uploads" wide>
          <ul class="uploads" aria-live="polite">
            {items.map((it) => (
              <UploadRow item={it} key={it.key} canView={can(auth, "sessions")} />
            ))}
          </ul>
        </Panel>
      )}
      <RecentJobs storeId={storeId} />
    </div>
  );
}

function UploadRow({ item, canView }: { item: Item; canView: boolean }) {
  const upPct = item.total ? Math.round((100 * item.loaded) / item.total) : 0;
  const jobPct = item.job ? Math.round(item.job.progress) : 0;
  return (
    <li class={`upload upload-${item.phase}`} data-testid="upload-item" data-phase={item.phase}>
      <div class="upload-head">
        <strong>{item.file.name}</strong>
        <span class="muted">{mb(item.file.size)}</span>
        {item.duplicate && <span class="badge">already uploaded</span>}
      </div>
      {item.explain && (
        <p class="note" data-testid="upload-explain">
          {item.explain}
        </p>
      )}
      <div class="bars">
        <label class="bar-label">
          Upload {upPct} %
          <progress max={100} value={upPct} aria-label={`upload of ${item.file.name}`} />
        </label>
        {(item.phase === "processing" || item.phase === "done" || (item.phase === "failed" && item.job)) && (
          <label class="bar-label">
            Processing {jobPct} %
            <progress max={100} value={jobPct} aria-label={`processing of ${item.file.name}`} />
          </label>
        )}
      </div>
      <p class={item.phase === "failed" ? "note error-text" : "note"} data-testid="upload-note">
        {item.note}
        {item.phase === "done" && item.sessionId && canView && (
          <>
            {" "}
            <Link href={`/sessions/${encodeURIComponent(item.sessionId)}`} data-testid="session-link">
              Open the session
            </Link>
          </>
        )}
      </p>
    </li>
  );
}

function RecentJobs({ storeId }: { storeId: string }) {
  const [jobs, setJobs] = useState<Job[] | null>(null);
  const [error, setError] = useState<string | null>(null);
  useEffect(() => {
    let alive = true;
    const tick = async () => {
      try {
        const r = await api.GET("/api/jobs", { params: { query: { store_id: storeId || undefined, limit: 20 } } });
        if (!alive) return;
        if (r.data) {
          setJobs(r.data);
          setError(null);
        } else setError(errorText(r.error, r.response.status));
      } catch (e) {
        if (alive) setError(errorText(e));
      }
    };
    tick();
    const id = setInterval(tick, 3000);
    return () => {
      alive = false;
      clearInterval(id);
    };
  }, [storeId]);

  async function cancel(id: number) {
    await api.POST("/api/jobs/{job_id}/cancel", { params: { path: { job_id: id } } });
  }

  return (
    <Panel title="Recent jobs" wide>
      {error && <ErrorBox message={error} />}
      {!jobs && !error && <Loading what="jobs" />}
      {jobs && !jobs.length && <Empty>No jobs yet for this store.</Empty>}
      {jobs && jobs.length > 0 && (
        <div class="table-wrap">
          <table>
            <thead>
              <tr>
                <th scope="col">File</th>
                <th scope="col">Store</th>
                <th scope="col" class="num">Size</th>
                <th scope="col">State</th>
                <th scope="col">Stage</th>
                <th scope="col">Progress</th>
                <th scope="col">Created</th>
                <th scope="col">Result</th>
              </tr>
            </thead>
            <tbody>
              {jobs.map((j) => (
                <tr key={j.id}>
                  <td title={`job #${j.id}`}>{j.file_name ?? `job #${j.id}`}</td>
                  <td>{j.store_name ?? j.store_id ?? "—"}</td>
                  <td class="num">{j.size_bytes != null ? mb(j.size_bytes) : "—"}</td>
                  <td>
                    <StatusBadge status={j.state} />
                  </td>
                  <td>{j.state === "running" || j.state === "queued" ? stageText(j) : "—"}</td>
                  <td>{Math.round(j.progress)} %</td>
                  <td>{fmtDate(j.created_at)}</td>
                  <td>
                    {j.state === "failed" && <span class="error-text">{j.error}</span>}
                    {j.state === "succeeded" && j.session_id && (
                      <Link href={`/sessions/${encodeURIComponent(j.session_id)}`}>session</Link>
                    )}
                    {(j.state === "queued" || j.state === "running") && (
                      <button type="button" class="link-button" onClick={() => cancel(j.id)}>
                        Cancel
                      </button>
                    )}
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
