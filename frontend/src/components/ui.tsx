import type { AnchorHTMLAttributes, ComponentChildren } from "preact";
import { onLinkClick } from "../router";

export function Link(props: AnchorHTMLAttributes<HTMLAnchorElement> & { href: string }) {
  return <a {...props} onClick={onLinkClick} />;
}

export function Loading({ what }: { what: string }) {
  return (
    <p class="state loading" role="status" aria-live="polite">
      <span class="spinner" aria-hidden="true" /> Loading {what}…
    </p>
  );
}

export function Empty({ children }: { children: ComponentChildren }) {
  return <div class="state empty">{children}</div>;
}

export function ErrorBox({ message, retry }: { message: string; retry?: () => void }) {
  return (
    <div class="state error" role="alert">
      <strong>Something went wrong.</strong> {message}
      {retry && (
        <button type="button" class="link-button" onClick={retry}>
          Try again
        </button>
      )}
    </div>
  );
}

export function Panel(props: {
  title: string;
  id?: string;
  actions?: ComponentChildren;
  children: ComponentChildren;
  wide?: boolean;
}) {
  const hid = props.id ? `${props.id}-title` : undefined;
  return (
    <section class={props.wide ? "panel wide" : "panel"} id={props.id} aria-labelledby={hid}>
      <header class="panel-head">
        <h2 id={hid}>{props.title}</h2>
        {props.actions && <div class="panel-actions">{props.actions}</div>}
      </header>
      {props.children}
    </section>
  );
}

export function StatusBadge({ status }: { status: string }) {
  return <span class={`badge badge-${status}`}>{status.replace("_", " ")}</span>;
}

export function fmtDuration(s: number | null | undefined): string {
  if (s == null || !isFinite(s)) return "—";
  const total = Math.round(s);
  const h = Math.floor(total / 3600);
  const m = Math.floor((total % 3600) / 60);
  const sec = total % 60;
  if (h) return `${h} h ${String(m).padStart(2, "0")} min`;
  if (m) return `${m} min ${String(sec).padStart(2, "0")} s`;
  return `${sec} s`;
}

export function fmtDate(iso: string | null | undefined): string {
  if (!iso) return "—";
  const d = new Date(iso);
  if (isNaN(d.getTime())) return iso;
  return d.toLocaleString(undefined, { dateStyle: "medium", timeStyle: "short", timeZone: "UTC" }) + " UTC";
}

/** A file size in MB with one decimal. */
export function fmtMB(n: number | null | undefined): string {
  return n == null ? "—" : `${(n / 1e6).toFixed(1)} MB`;
}

export function fmtNum(x: number | null | undefined, digits = 1, unit = ""): string {
  if (x == null || !isFinite(x)) return "—";
  return `${x.toLocaleString(undefined, { maximumFractionDigits: digits, minimumFractionDigits: digits })}${unit}`;
}

export function fmtPct(x: number | null | undefined): string {
  if (x == null || !isFinite(x)) return "—";
  return `${(x * 100).toFixed(1)} %`;
}

/** The one page a signed-in user sees at a URL their role may not open. */
export function Forbidden({ roles, what }: { roles: string[]; what?: string }) {
  const names = roles.length > 1 ? `${roles.slice(0, -1).join(", ")} or ${roles[roles.length - 1]}` : roles[0];
  return (
    <div class="page" data-testid="forbidden">
      <h1>You need the {names} role to see this page</h1>
      <p class="muted">
        {what ? `${what} is` : "This page is"} not part of what your account may do. Ask an administrator if you need it, or{" "}
        <Link href="/">go to your start page</Link>.
      </p>
    </div>
  );
}

/** A labelled note above a page, e.g. when simulated data is part of what it shows. */
export function Banner({ children, testId }: { children: ComponentChildren; testId?: string }) {
  return (
    <div class="banner" role="note" data-testid={testId}>
      {children}
    </div>
  );
}
