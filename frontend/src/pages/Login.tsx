import { useState } from "preact/hooks";
import { login, useAuth } from "../auth";
import { navigate } from "../router";

export function LoginPage({ next }: { next: string }) {
  const auth = useAuth();
  const [username, setUsername] = useState("");
  const [password, setPassword] = useState("");
  const [error, setError] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);
  async function submit(e: Event) {
    e.preventDefault();
    setBusy(true);
    setError(null);
    const err = await login(username.trim(), password);
    setBusy(false);
    if (err) setError(err.includes("401") || /invalid|wrong|incorrect/i.test(err) ? "The user name or password is wrong." : err);
    else navigate(next || "/");
  }
  return (
    <main class="login" id="main">
      <form class="login-card" onSubmit={submit} aria-labelledby="login-title">
        <h1 id="login-title">
          <span class="logo" aria-hidden="true">◧</span> EgoCart Analytics
        </h1>
        <p class="muted">Sign in to see your stores.</p>
        {auth.state === "anonymous" && auth.message && <p class="note">{auth.message}</p>}
        <label>
          User name
          <input name="username" autoComplete="username" value={username} onInput={(e) => setUsername(e.currentTarget.value)} required autoFocus />
        </label>
        <label>
          Password
          <input name="password" type="password" autoComplete="current-password" value={password} onInput={(e) => setPassword(e.currentTarget.value)} required />
        </label>
        {error && (
          <p class="error-text" role="alert">
            {error}
          </p>
        )}
        <button type="submit" class="primary" disabled={busy}>
          {busy ? "Signing in…" : "Sign in"}
        </button>
      </form>
    </main>
  );
}
