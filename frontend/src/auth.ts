// Who is signed in, and what their role may do. A 404 from /api/auth/me means the
// server runs without accounts: everything is shown and no login is asked for.
import { useEffect, useState } from "preact/hooks";
import { calls, type Role, type User } from "./api/calls";
import type { Schemas } from "./api/client";
import { csrfToken } from "./api/client";

export type Auth =
  | { state: "loading" }
  | { state: "disabled" }
  | { state: "anonymous"; message?: string }
  | { state: "user"; user: User };

let auth: Auth = { state: "loading" };
const listeners = new Set<(a: Auth) => void>();

function set(a: Auth) {
  auth = a;
  listeners.forEach((l) => l(a));
}

export async function refreshAuth(): Promise<void> {
  // Signed-in browsers carry the CSRF cookie set at login: without it nobody is signed in,
  // so the login page shows at once, without a 401 from /api/auth/me in the console.
  if (!csrfToken()) {
    set({ state: "anonymous" });
    return;
  }
  const r = await calls.me();
  if (r.state === "missing") set({ state: "disabled" });
  else if (r.state === "ok") set({ state: "user", user: r.data });
  else set({ state: "anonymous" });
}

window.addEventListener("egocart:unauthorized", () => {
  if (auth.state === "user") set({ state: "anonymous", message: "Your session ended; please sign in again." });
});

export async function login(username: string, password: string): Promise<string | null> {
  const r = await calls.login(username, password);
  if (r.state === "ok") {
    // the page's own clock for `egocart bench first-paint` (see FloorPlan's heatmap mark)
    performance.mark("egocart:signed-in");
    set({ state: "user", user: r.data.user });
    return null;
  }
  if (r.state === "missing") {
    set({ state: "disabled" });
    return null;
  }
  if (r.state === "error") return r.message;
  return "Signing in failed.";
}

export async function logout(): Promise<void> {
  await calls.logout();
  set({ state: "anonymous", message: "You are signed out." });
}

export function useAuth(): Auth {
  const [a, setA] = useState(auth);
  useEffect(() => {
    listeners.add(setA);
    setA(auth);
    return () => void listeners.delete(setA);
  }, []);
  return a;
}

/** A part of the product; the names and who may use each come from the API's route policy
 * (`PermissionTable` in the generated schema, filled by /api/auth/me and the login answer). */
export type Permission = keyof Schemas["PermissionTable"];

function allowed(a: Auth, what: Permission): Role[] {
  return a.state === "user" ? a.user.permissions[what] : ["admin"];
}

/** The roles that may do something (for "You need the … role" pages). */
export function rolesFor(what: Permission, a: Auth = auth): Role[] {
  const others = allowed(a, what).filter((r) => r !== "admin");
  return others.length ? others : ["admin"];
}

export function can(a: Auth, what: Permission): boolean {
  if (a.state === "disabled") return true;
  if (a.state !== "user") return false;
  return allowed(a, what).includes(a.user.role);
}
