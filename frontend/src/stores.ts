import { useEffect, useState } from "preact/hooks";
import { api, load, type Loaded, type Store } from "./api/client";

let cache: Promise<Loaded<Store[]>> | null = null;
let generation = 0;

/** Drop the cached list (after a store was created, edited or deleted). */
export function reloadStores(): void {
  cache = null;
  generation += 1;
}

function fetchStores(): Promise<Loaded<Store[]>> {
  if (cache) return cache;
  const gen = generation;
  const p = load(() => api.GET("/api/stores"));
  cache = p;
  p.then((r) => {
    // Only forget a failed answer if it is still the current one: an older request that
    // resolves late must never clear (or stand in for) a list fetched after reloadStores().
    if (r.state !== "ok" && gen === generation && cache === p) cache = null;
  });
  return p;
}

/** The stores list, fetched once per page load (stores change rarely).
 *
 * `expect`: a store id the caller knows exists (the page of a store just created). When the
 * cached list lacks it, the list is fetched again once before the page says "no such store":
 * a list cached before the store was created must not hide it for the rest of the page load.
 */
export function useStores(expect?: string): Loaded<Store[]> {
  const [s, setS] = useState<Loaded<Store[]>>({ state: "loading" });
  useEffect(() => {
    let alive = true;
    fetchStores().then((r) => {
      if (!alive) return;
      if (expect !== undefined && r.state === "ok" && !r.data.some((x) => x.id === expect)) {
        reloadStores();
        fetchStores().then((r2) => {
          if (alive) setS(r2);
        });
        return;
      }
      setS(r);
    });
    return () => {
      alive = false;
    };
  }, [expect]);
  return s;
}

/** Load anything on dependency change, with loading/error/missing states. */
export function useLoad<T>(
  fn: () => Promise<Loaded<T>>,
  deps: unknown[],
): [Loaded<T>, () => void, boolean] {
  const [s, setS] = useState<Loaded<T>>({ state: "loading" });
  const [busy, setBusy] = useState(true);
  const [tick, setTick] = useState(0);
  useEffect(() => {
    let alive = true;
    // keep showing the previous result while the new one loads (no flicker on filter changes)
    setS((prev) => (prev.state === "ok" ? prev : { state: "loading" }));
    setBusy(true);
    fn().then((r) => {
      if (!alive) return;
      setS(r);
      setBusy(false);
    });
    return () => {
      alive = false;
    };
  }, [...deps, tick]);
  return [s, () => setTick((t) => t + 1), busy];
}
