import { useState } from "preact/hooks";
import type { Store, Zone } from "../api/client";
import { calls } from "../api/calls";
import { can, useAuth } from "../auth";
import { navigate } from "../router";
import { reloadStores, useStores } from "../stores";
import { FloorPlan } from "../components/FloorPlan";
import { OKABE_ITO } from "../components/colors";
import { Empty, ErrorBox, Link, Loading, Panel, fmtNum } from "../components/ui";

export function StoresPage() {
  const stores = useStores();
  const auth = useAuth();
  return (
    <div class="page">
      <h1>Stores</h1>
      {can(auth, "setup") && <CreateStore />}
      {stores.state === "loading" && <Loading what="stores" />}
      {stores.state === "error" && <ErrorBox message={stores.message} />}
      {stores.state === "ok" && !stores.data.length && <Empty>No store yet.</Empty>}
      {stores.state === "ok" && (
        <div class="store-cards">
          {stores.data.map((s) => (
            <article class="card" key={s.id}>
              <h2>{s.name}</h2>
              <p class="muted small">
                {fmtNum(s.width_m, 1)} × {fmtNum(s.height_m, 1)} m · {s.zones.length} zones · {s.has_model ? "localization model ready" : "no localization model yet"}
              </p>
              <div class="thumb">
                <FloorPlan store={s} label={`Floor plan of ${s.name}`} />
              </div>
              <p class="card-actions">
                <Link class="button" href={`/dashboard?store_id=${encodeURIComponent(s.id)}`}>
                  Dashboard
                </Link>
                <Link class="button" href={`/sessions?store_id=${encodeURIComponent(s.id)}`}>
                  Sessions
                </Link>
                {can(auth, "setup") && (
                  <Link class="button" href={`/stores/${encodeURIComponent(s.id)}/setup`}>
                    Set up
                  </Link>
                )}
                {can(auth, "setup") && (
                  <Link class="button" href={`/stores/${encodeURIComponent(s.id)}/mapping`}>
                    Onboard
                  </Link>
                )}
              </p>
            </article>
          ))}
        </div>
      )}
    </div>
  );
}

function CreateStore() {
  const [open, setOpen] = useState(false);
  const [slug, setSlug] = useState("");
  const [name, setName] = useState("");
  const [w, setW] = useState("40");
  const [h, setH] = useState("25");
  const [msg, setMsg] = useState<{ error: boolean; text: string } | null>(null);
  async function submit(e: Event) {
    e.preventDefault();
    setMsg(null);
    const r = await calls.createStore({ slug, name, width_m: Number(w), height_m: Number(h), zones: [] });
    if (r.state === "ok") {
      reloadStores();
      navigate(`/stores/${encodeURIComponent(r.data.id)}/setup`);
    } else if (r.state === "missing") setMsg({ error: true, text: "This server cannot create stores yet (POST /api/stores is missing)." });
    else if (r.state === "error") setMsg({ error: true, text: r.message });
  }
  if (!open)
    return (
      <p>
        <button type="button" class="primary" onClick={() => setOpen(true)}>
          New store…
        </button>
      </p>
    );
  return (
    <Panel title="New store" wide>
      <form class="form-row" onSubmit={submit}>
        <label>
          Short id
          <input value={slug} pattern="[a-z0-9][a-z0-9-]{0,62}" required onInput={(e) => setSlug(e.currentTarget.value)} placeholder="main-street" />
        </label>
        <label>
          Name
          <input value={name} required onInput={(e) => setName(e.currentTarget.value)} placeholder="Main Street supermarket" />
        </label>
        <label>
          Width (m)
          <input type="number" min="1" step="0.1" value={w} onInput={(e) => setW(e.currentTarget.value)} />
        </label>
        <label>
          Depth (m)
          <input type="number" min="1" step="0.1" value={h} onInput={(e) => setH(e.currentTarget.value)} />
        </label>
        <button type="submit" class="primary">
          Create
        </button>
        <button type="button" class="link-button" onClick={() => setOpen(false)}>
          Cancel
        </button>
      </form>
      {msg && <p class={msg.error ? "error-text" : "note"}>{msg.text}</p>}
    </Panel>
  );
}

export function StoreSetupPage({ id }: { id: string }) {
  const stores = useStores();
  const auth = useAuth();
  if (!can(auth, "setup")) return <ErrorBox message="Only administrators can set up stores." />;
  if (stores.state === "loading") return <Loading what="the store" />;
  if (stores.state === "error") return <ErrorBox message={stores.message} />;
  const store = stores.state === "ok" ? stores.data.find((s) => s.id === id) : undefined;
  if (!store) return <Empty>There is no store “{id}”.</Empty>;
  return <Setup store={store} />;
}

function Setup(props: { store: Store }) {
  const [store, setStore] = useState<Store>(props.store);
  const [zones, setZones] = useState<Zone[]>(props.store.zones);
  const [draft, setDraft] = useState<[number, number][]>([]);
  const [zname, setZname] = useState("");
  const [dept, setDept] = useState("");
  const [msg, setMsg] = useState<{ error: boolean; text: string } | null>(null);
  const [w, setW] = useState(String(store.width_m));
  const [h, setH] = useState(String(store.height_m));
  const [file, setFile] = useState<File | null>(null);
  const [bust, setBust] = useState(0);
  // the image URL stays the same after an upload: a query string defeats the browser cache
  const preview: Store = {
    ...store,
    zones,
    floorplan_url: store.floorplan_url && bust ? `${store.floorplan_url}?v=${bust}` : store.floorplan_url,
  };

  const report = (r: { state: string; message?: string }, ok: string) =>
    setMsg(
      r.state === "ok"
        ? { error: false, text: ok }
        : r.state === "missing"
          ? { error: true, text: "This server cannot change stores yet (the store setup endpoints are missing)." }
          : { error: true, text: r.message ?? "failed" },
    );

  async function saveFloorplan(e: Event) {
    e.preventDefault();
    if (!file) return;
    const r = await calls.putFloorplan(store.id, file, Number(w), Number(h));
    report(r, `Floor plan saved: the image spans ${w} × ${h} m.`);
    if (r.state === "ok") {
      setStore(r.data);
      setBust(Date.now());
      reloadStores();
    }
  }
  async function saveZones() {
    const r = await calls.putZones(store.id, zones);
    report(r, `${zones.length} ${zones.length === 1 ? "zone" : "zones"} saved.`);
    if (r.state === "ok") {
      setStore(r.data);
      setZones(r.data.zones);
      reloadStores();
    }
  }
  function addZone() {
    if (draft.length < 3 || !zname.trim()) return;
    const idx = zones.reduce((m, z) => Math.max(m, z.zone_index), -1) + 1;
    setZones([...zones, { zone_index: idx, name: zname.trim(), department: dept.trim() || zname.trim(), color: OKABE_ITO[idx % OKABE_ITO.length], polygon: draft }]);
    setDraft([]);
    setZname("");
    setDept("");
  }
  async function importZones(f: File) {
    try {
      const parsed = JSON.parse(await f.text());
      const list = (Array.isArray(parsed) ? parsed : parsed.zones) as Zone[];
      if (!Array.isArray(list) || !list.every((z) => typeof z.name === "string" && Array.isArray(z.polygon))) throw new Error("expected a list of zones with name and polygon");
      setZones(list.map((z, i) => ({ zone_index: z.zone_index ?? i, name: z.name, department: z.department ?? z.name, color: z.color ?? OKABE_ITO[i % OKABE_ITO.length], polygon: z.polygon })));
      setMsg({ error: false, text: `${list.length} zones read from ${f.name}; press “Save zones” to keep them.` });
    } catch (e) {
      setMsg({ error: true, text: `${f.name} is not a zones file: ${e instanceof Error ? e.message : e}` });
    }
  }

  return (
    <div class="page">
      <p class="crumbs">
        <Link href="/stores">Stores</Link> / {store.name}
      </p>
      <h1>Set up {store.name}</h1>
      {msg && (
        <p class={msg.error ? "state error" : "state empty"} role="status" data-testid="setup-message">
          {msg.text}
        </p>
      )}
      <div class="session-grid">
        <Panel title="Zones: click the plan to draw" id="zones-draw">
          <FloorPlan
            store={preview}
            draft={draft}
            onPoint={(x, y) => setDraft([...draft, [x, y]])}
            label={`Floor plan of ${store.name} for drawing zones`}
            testId="setup-floorplan"
          />
          <p class="muted small">
            Click the corners of a zone in order, name it, then add it. Points are in metres from the plan's bottom-left corner
            {draft.length > 0 && <>: {draft.map(([x, y]) => `(${x}, ${y})`).join(" ")}</>}.
          </p>
          <div class="form-row">
            <label>
              Zone name
              <input value={zname} onInput={(e) => setZname(e.currentTarget.value)} />
            </label>
            <label>
              Department
              <input value={dept} onInput={(e) => setDept(e.currentTarget.value)} />
            </label>
            <button type="button" class="primary" disabled={draft.length < 3 || !zname.trim()} onClick={addZone}>
              Add zone ({draft.length} points)
            </button>
            <button type="button" class="link-button" onClick={() => setDraft([])} disabled={!draft.length}>
              Clear points
            </button>
          </div>
        </Panel>
        <div>
          <Panel title="Floor plan and scale">
            <form onSubmit={saveFloorplan} class="stack">
              <label>
                Image (PNG or JPEG, spanning the whole store)
                <input type="file" accept="image/png,image/jpeg" onChange={(e) => setFile(e.currentTarget.files?.[0] ?? null)} />
              </label>
              <div class="form-row">
                <label>
                  Width (m)
                  <input type="number" min="1" step="0.1" value={w} onInput={(e) => setW(e.currentTarget.value)} />
                </label>
                <label>
                  Depth (m)
                  <input type="number" min="1" step="0.1" value={h} onInput={(e) => setH(e.currentTarget.value)} />
                </label>
              </div>
              <button type="submit" class="primary" disabled={!file}>
                Save floor plan
              </button>
            </form>
          </Panel>
          <Panel title={`Zones (${zones.length})`}>
            <label>
              Import zones (JSON list or store.json)
              <input type="file" accept="application/json,.json" onChange={(e) => e.currentTarget.files?.[0] && importZones(e.currentTarget.files[0])} />
            </label>
            <ul class="zone-list">
              {zones.map((z) => (
                <li key={z.zone_index}>
                  <span class="swatch" style={{ background: z.color }} /> {z.name} <span class="muted small">({z.department})</span>
                  <button type="button" class="link-button" aria-label={`Remove zone ${z.name}`} onClick={() => setZones(zones.filter((x) => x !== z))}>
                    remove
                  </button>
                </li>
              ))}
            </ul>
            <button type="button" class="primary" onClick={saveZones}>
              Save zones
            </button>
          </Panel>
        </div>
      </div>
    </div>
  );
}
