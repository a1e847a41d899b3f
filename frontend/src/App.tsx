import { useEffect } from "preact/hooks";
import { can, logout, refreshAuth, rolesFor, useAuth, type Auth, type Permission } from "./auth";
import { match, navigate, useLocation } from "./router";
import { Forbidden, Link, Loading } from "./components/ui";
import { DashboardPage } from "./pages/Dashboard";
import { LoginPage } from "./pages/Login";
import { MappingPage } from "./pages/Mapping";
import { SessionPage } from "./pages/SessionPage";
import { SessionsPage } from "./pages/Sessions";
import { StoreSetupPage, StoresPage } from "./pages/Stores";
import { UploadPage } from "./pages/Upload";

const TITLES: [string, string][] = [
  ["/dashboard", "Dashboard"],
  ["/sessions", "Sessions"],
  ["/upload", "Upload"],
  ["/stores", "Stores"],
  ["/login", "Sign in"],
];

export function App() {
  const auth = useAuth();
  const loc = useLocation();
  useEffect(() => void refreshAuth(), []);

  useEffect(() => {
    const t = TITLES.find(([p]) => loc.path.startsWith(p));
    document.title = t ? `${t[1]} · EgoCart Analytics` : "EgoCart Analytics";
  }, [loc.path]);

  if (auth.state === "loading") return <Loading what="EgoCart Analytics" />;
  if (auth.state === "anonymous" || loc.path === "/login") {
    if (auth.state !== "anonymous") return <Redirect to={loc.query.get("next") || "/"} />;
    return <LoginPage next={loc.path === "/login" ? (loc.query.get("next") ?? "/") : loc.path + (loc.query.toString() ? `?${loc.query}` : "")} />;
  }

  const home = can(auth, "view") ? "/dashboard" : "/upload";
  if (loc.path === "/") return <Redirect to={home + window.location.search} />;
  const nav: [string, string, boolean][] = [
    ["/dashboard", "Dashboard", can(auth, "view")],
    ["/sessions", "Sessions", can(auth, "sessions")],
    ["/upload", "Upload", can(auth, "upload")],
    ["/stores", "Stores", can(auth, "view") || can(auth, "setup")],
  ];

  return (
    <>
      <a class="skip" href="#main">
        Skip to content
      </a>
      <header class="top">
        <Link href={home} class="brand">
          <span class="logo" aria-hidden="true">◧</span> EgoCart Analytics
        </Link>
        <nav aria-label="Main">
          {nav
            .filter(([, , ok]) => ok)
            .map(([href, label]) => (
              <Link key={href} href={href} aria-current={loc.path.startsWith(href) ? "page" : undefined}>
                {label}
              </Link>
            ))}
        </nav>
        <div class="who">
          {auth.state === "user" && (
            <>
              <span class="muted small">
                {auth.user.username} · {auth.user.role}
              </span>
              <button type="button" class="link-button" onClick={() => logout()}>
                Sign out
              </button>
            </>
          )}
        </div>
      </header>
      <main id="main" tabIndex={-1}>
        <Route path={loc.path} auth={auth} />
      </main>
    </>
  );
}

function Route({ path, auth }: { path: string; auth: Auth }) {
  let m: Record<string, string> | null;
  // a page the role may not open: one sentence, never the page's own failing requests
  const need = (p: Permission, page: preact.JSX.Element, what: string) =>
    can(auth, p) ? page : <Forbidden roles={rolesFor(p)} what={what} />;
  if (path === "/dashboard") return need("view", <DashboardPage />, "The store dashboard");
  if (path === "/sessions") return need("sessions", <SessionsPage />, "The session list");
  if ((m = match("/sessions/:id", path))) return need("sessions", <SessionPage id={m.id} key={m.id} />, "A session");
  if (path === "/upload") return need("upload", <UploadPage />, "Uploading videos");
  if (path === "/stores") {
    return can(auth, "view") || can(auth, "setup") ? <StoresPage /> : <Forbidden roles={rolesFor("view")} what="The store list" />;
  }
  if ((m = match("/stores/:id/setup", path))) return need("setup", <StoreSetupPage id={m.id} />, "Store setup");
  if ((m = match("/stores/:id/mapping", path))) return need("setup", <MappingPage id={m.id} key={m.id} />, "Store onboarding");
  return (
    <div class="page">
      <h1>Page not found</h1>
      <p>
        There is nothing at <code>{path}</code>. <Link href="/">Go to the start page</Link>.
      </p>
    </div>
  );
}

function Redirect({ to }: { to: string }) {
  useEffect(() => navigate(to, true), [to]);
  return null;
}
