import { useEffect, useMemo, useState } from "preact/hooks";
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

/** The store id rule, as the API checks it (backend/stores/schemas.py StoreCreate.slug). */
export const SLUG_PATTERN = "[a-z0-9][a-z0-9_\\-]{0,62}";
const SLUG_HELP = "1–63 lowercase letters, digits, “-” or “_”, starting with a letter or digit (e.g. main-street).";

function friendly(message: string): string {
  // the API's validation of the id names its regular expression: say the rule in words
  return /slug/.test(message) ? `The short id is not valid: ${SLUG_HELP}` : message;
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
    else if (r.state === "error") setMsg({ error: true, text: friendly(r.message) });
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
          <input
            value={slug}
            // valid with the `v` flag browsers compile `pattern` with: the hyphen is escaped
            pattern={SLUG_PATTERN}
            required
            maxLength={63}
            aria-describedby="slug-help"
            onInput={(e) => {
              e.currentTarget.setCustomValidity("");
              setSlug(e.currentTarget.value);
            }}
            onInvalid={(e) => e.currentTarget.setCustomValidity(SLUG_HELP)}
            placeholder="main-street"
            data-testid="store-slug"
          />
          <span id="slug-help" class="muted small">
            {SLUG_HELP}
          </span>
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
      {msg && (
        <p class={msg.error ? "error-text" : "note"} data-testid="create-message">
          {msg.text}
        </p>
      )}
    </Panel>
  );
}

export function StoreSetupPage({ id }: { id: string }) {
  const stores = useStores(id);
  if (stores.state === "loading") return <Loading what="the store" />;
  if (stores.state === "error") return <ErrorBox message={stores.message} />;
  const store = stores.state === "ok" ? stores.data.find((s) => s.id === id) : undefined;
  if (!store) return <Empty>There is no store “{id}”.</Empty>;
  return <Setup store={store} />;
}

/** The zone a store gets when created without zones: the whole floor, until zones are drawn. */
function isDefaultZone(z: Zone, s: Store): boolean {
  if (z.name !== "Whole store" || z.polygon.length !== 4) return false;
  const xs = z.polygon.map((p) => p[0]), ys = z.polygon.map((p) => p[1]);
  return Math.min(...xs) === 0 && Math.min(...ys) === 0 && Math.max(...xs) === s.width_m && Math.max(...ys) === s.height_m;
}

/** "0,0 5,0 5,8 0,8" or "(0, 0) (5, 0) …" → corners in metres, or a sentence saying what is wrong. */
export function parseCorners(text: string, s: Store): [number, number][] | string {
  const nums = (text.match(/-?\d+(?:\.\d+)?/g) ?? []).map(Number);
  if (nums.length % 2) return "Give the corners as pairs x, y (an odd number of values was typed).";
  const pts: [number, number][] = [];
  for (let i = 0; i < nums.length; i += 2) pts.push([nums[i], nums[i + 1]]);
  if (pts.length < 3) return "A zone needs at least 3 corners.";
  const out = pts.find(([x, y]) => x < 0 || y < 0 || x > s.width_m || y > s.height_m);
  if (out) return `(${out[0]}, ${out[1]}) is outside the ${s.width_m} × ${s.height_m} m plan.`;
  return pts;
}

function Setup(props: { store: Store }) {
  const [store, setStore] = useState<Store>(props.store);
  // the hidden default zone is shown for what it is, and dropped once zones are drawn
  const [zones, setZones] = useState<Zone[]>(props.store.zones.filter((z) => !isDefaultZone(z, props.store)));
  const hasDefault = store.zones.some((z) => isDefaultZone(z, store));
  const [typed, setTyped] = useState("");
  const [typedError, setTypedError] = useState<string | null>(null);
  const [draft, setDraft] = useState<[number, number][]>([]);
  const [zname, setZname] = useState("");
  const [dept, setDept] = useState("");
  const [msg, setMsg] = useState<{ error: boolean; text: string } | null>(null);
  const [w, setW] = useState(String(store.width_m));
  const [h, setH] = useState(String(store.height_m));
  const [file, setFile] = useState<File | null>(null);
  const [bust, setBust] = useState(0);
  // the chosen image shows on the plan at once (before and after saving), from the browser's copy
  const local = useMemo(() => (file ? URL.createObjectURL(file) : null), [file]);
  useEffect(() => () => void (local && URL.revokeObjectURL(local)), [local]);
  // the image URL stays the same after an upload: a query string defeats the browser cache
  const preview: Store = {
    ...store,
    width_m: Number(w) > 0 ? Number(w) : store.width_m,
    height_m: Number(h) > 0 ? Number(h) : store.height_m,
    zones: [...zones, ...(zones.length ? [] : store.zones.filter((z) => isDefaultZone(z, store)))],
    floorplan_url: local ?? (store.floorplan_url && bust ? `${store.floorplan_url}?v=${bust}` : store.floorplan_url),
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
    if (!zones.length) {
      setMsg({ error: true, text: "Draw or type at least one zone first: a store needs one." });
      return;
    }
    const r = await calls.putZones(store.id, zones);
    report(r, `${zones.length} ${zones.length === 1 ? "zone" : "zones"} saved.`);
    if (r.state === "ok") {
      setStore(r.data);
      setZones(r.data.zones);
      reloadStores();
    }
  }
  function useTyped() {
    const got = parseCorners(typed, preview);
    if (typeof got === "string") setTypedError(got);
    else {
      setTypedError(null);
      setDraft(got);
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
          <div class="form-row">
            <label>
              Or type the corners (x, y in metres)
              <input
                value={typed}
                placeholder="0,0 5,0 5,8 0,8"
                onInput={(e) => setTyped(e.currentTarget.value)}
                onKeyDown={(e) => e.key === "Enter" && (e.preventDefault(), useTyped())}
                aria-invalid={typedError ? "true" : undefined}
                aria-describedby="typed-help"
              />
            </label>
            <button type="button" onClick={useTyped} disabled={!typed.trim()}>
              Use these corners
            </button>
          </div>
          <p id="typed-help" class={typedError ? "error-text small" : "muted small"} role={typedError ? "alert" : undefined}>
            {typedError ?? "Pairs of numbers, one pair per corner, in order around the zone."}
          </p>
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
            {hasDefault && (
              <p class="muted small" data-testid="default-zone-note">
                {zones.length
                  ? "The default “Whole store” zone is replaced by the zones below when you save them."
                  : "Until you save drawn zones, the whole floor counts as one zone, “Whole store”."}
              </p>
            )}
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
