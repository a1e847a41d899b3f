import { useEffect } from "preact/hooks";
import { can, logout, refreshAuth, useAuth } from "./auth";
import { match, navigate, useLocation } from "./router";
import { Link, Loading } from "./components/ui";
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
        <Route path={loc.path} />
      </main>
    </>
  );
}

function Route({ path }: { path: string }) {
  let m: Record<string, string> | null;
  if (path === "/dashboard") return <DashboardPage />;
  if (path === "/sessions") return <SessionsPage />;
  if ((m = match("/sessions/:id", path))) return <SessionPage id={m.id} key={m.id} />;
  if (path === "/upload") return <UploadPage />;
  if (path === "/stores") return <StoresPage />;
  if ((m = match("/stores/:id/setup", path))) return <StoreSetupPage id={m.id} />;
  if ((m = match("/stores/:id/mapping", path))) return <MappingPage id={m.id} key={m.id} />;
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
