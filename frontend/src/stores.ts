import { useEffect, useState } from "preact/hooks";
import { api, load, type Loaded, type Store } from "./api/client";

let cache: Promise<Loaded<Store[]>> | null = null;

export function reloadStores(): void {
  cache = null;
}

/** The stores list, fetched once per page load (stores change rarely). */
export function useStores(): Loaded<Store[]> {
  const [s, setS] = useState<Loaded<Store[]>>({ state: "loading" });
  useEffect(() => {
    let alive = true;
    cache ??= load(() => api.GET("/api/stores"));
    cache.then((r) => {
      if (r.state !== "ok") cache = null;
      if (alive) setS(r);
    });
    return () => {
      alive = false;
    };
  }, []);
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
