"""The `egocart` process commands: serve, worker, migrate, demo, create-admin."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time

import click

from backend.core.processes import stop_processes
from backend.core.settings import get_settings


def _logging(verbose: bool = False) -> None:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )


@click.command()
def migrate() -> None:
    """Upgrade the metadata DB to the newest schema (alembic upgrade head)."""
    from backend.db.migrate import upgrade

    settings = get_settings()
    settings.ensure_dirs()
    upgrade(settings.sqlalchemy_url)
    click.echo(f"database at {settings.sqlalchemy_url.split('@')[-1]} is at the newest schema")


@click.command()
@click.option("--host", default=None, help="Bind address (default from settings).")
@click.option("--port", default=None, type=int, help="Port (default from settings).")
@click.option("--no-migrate", is_flag=True, help="Skip the migration prestart step.")
def serve(host: str | None, port: int | None, no_migrate: bool) -> None:
    """Run the API, serving the built frontend at /."""
    import uvicorn

    from backend.api.main import create_app
    from backend.db.migrate import upgrade

    _logging()
    settings = get_settings()
    settings.ensure_dirs()
    if not no_migrate:
        upgrade(settings.sqlalchemy_url)
    uvicorn.run(create_app(settings), host=host or settings.host, port=port or settings.port)


@click.command()
@click.option(
    "--concurrency", type=int, default=None, help="Jobs run at once (default from settings)."
)
@click.option(
    "--exit-when-idle", is_flag=True, help="Stop when the queue is empty (scripts, tests)."
)
def worker(concurrency: int | None, exit_when_idle: bool) -> None:
    """Claim jobs and run each in a child process with a timeout."""
    from worker.runner import Worker

    _logging()
    settings = get_settings()
    if concurrency:
        settings = settings.model_copy(update={"worker_concurrency": concurrency})
    settings.ensure_dirs()
    w = Worker(settings)
    signal.signal(signal.SIGTERM, lambda *_: w.stop())
    click.echo(f"worker {w.worker_id} polling {settings.sqlalchemy_url.split('@')[-1]}")
    w.run(exit_when_idle=exit_when_idle)


@click.command("create-admin")
@click.option("--username", prompt=True)
@click.password_option()
def create_admin(username: str, password: str) -> None:
    """Create the first admin account."""
    from backend.accounts.models import Role
    from backend.accounts.service import create_user
    from backend.db.migrate import upgrade
    from backend.db.session import session_scope

    settings = get_settings()
    settings.ensure_dirs()
    upgrade(settings.sqlalchemy_url)
    try:
        with session_scope(settings.sqlalchemy_url) as db:
            create_user(db, username=username, password=password, role=Role.admin)
    except ValueError as exc:
        raise click.ClickException(str(exc)) from exc
    click.echo(f"admin {username!r} created")


@click.command()
@click.option("--prepare-only", is_flag=True, help="Prepare data, do not start the servers.")
@click.option("--preset", default="demo", show_default=True, help="Demo store preset.")
@click.option("--seed", default=7, show_default=True, help="Demo store seed.")
def demo(prepare_only: bool, preset: str, seed: int) -> None:
    """Prepare the demo store, its model and its data (each step cached), then serve."""
    from backend.demo import prepare_demo

    _logging()
    settings = get_settings()
    # Before any work: another instance serving this port or holding the analytics DB would
    # leave this one half-started (its API failing on the DuckDB lock behind the old server).
    problem = another_instance(settings, check_port=not prepare_only)
    if problem:
        raise click.ClickException(problem)
    prepare_demo(settings, preset=preset, seed=seed)
    if prepare_only:
        return
    url = f"http://{settings.host}:{settings.port}/"
    env = dict(os.environ)
    procs = [
        subprocess.Popen([sys.executable, "-m", "backend.cli", "serve", "--no-migrate"], env=env),
        subprocess.Popen([sys.executable, "-m", "backend.cli", "worker"], env=env),
    ]
    _wait_ready(url + "api/health", procs[0])
    click.secho(
        f"\nEgoCart Analytics is running at {url}  (Ctrl-C stops it)\n", fg="green", bold=True
    )
    for line in _demo_accounts_text(settings):
        click.echo(line)
    try:
        while all(p.poll() is None for p in procs):
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        stop_processes(procs)


def another_instance(settings: object, *, check_port: bool = True) -> str | None:
    """Why this data dir / port is already taken by a running instance, or None."""
    import socket

    from backend.core.settings import Settings

    assert isinstance(settings, Settings)
    if check_port:
        with socket.socket() as sock:
            try:
                sock.bind((settings.host, settings.port))
            except OSError:
                return (
                    f"port {settings.port} on {settings.host} is already in use (another "
                    "`make demo` or `egocart serve` is running?); stop it, or pick another "
                    "port with EGOCART_PORT"
                )
    path = settings.duckdb_path
    if path.exists():
        import duckdb

        try:
            duckdb.connect(str(path)).close()
        except duckdb.IOException as exc:
            return (
                f"the analytics database {path} is locked by another process (another "
                f"`make demo`, `egocart serve` or worker on this data dir?); stop it first ({exc})"
            )
    return None


def _wait_ready(url: str, proc: subprocess.Popen[bytes], timeout: float = 60) -> None:
    import httpx

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise click.ClickException("the API exited during start-up")
        try:
            if httpx.get(url, timeout=2).status_code < 500:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    raise click.ClickException(f"the API did not answer at {url} within {timeout:.0f} s")


def _demo_accounts_text(settings: object) -> list[str]:
    from backend.demo import DEMO_ACCOUNTS

    if not DEMO_ACCOUNTS:
        return []
    lines = ["Demo accounts (username / password / role):"]
    lines += [f"  {u} / {p} / {r}" for u, p, r in DEMO_ACCOUNTS]
    return lines
