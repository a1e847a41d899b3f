"""Rules of the house that code review alone would miss."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from click.testing import CliRunner

from backend.cli import BENCHES, COMMANDS, main

REPO = Path(__file__).resolve().parents[2]


def test_backend_never_imports_torch_or_cv2() -> None:
    """Import every backend module (and build the app); neither torch nor cv2 may load."""
    code = """
import importlib, pkgutil, sys
import backend
for m in pkgutil.walk_packages(backend.__path__, 'backend.'):
    importlib.import_module(m.name)
from backend.api.main import create_app
create_app()
bad = sorted(n for n in ('torch', 'cv2') if n in sys.modules)
print('LOADED:' + ','.join(bad))
"""
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout
    assert "LOADED:\n" in out or out.strip().endswith("LOADED:"), out


def test_every_command_has_help() -> None:
    runner = CliRunner()
    top = runner.invoke(main, ["--help"])
    assert top.exit_code == 0
    for name in ("serve", "worker", "migrate", "demo"):
        assert name in top.output
        result = runner.invoke(main, [name, "--help"])
        assert result.exit_code == 0, (name, result.output)
        assert "Usage:" in result.output


def test_lazy_commands_resolve_to_click_commands() -> None:
    """Every name in the CLI tables points at a real command (nothing dangling)."""
    import importlib

    import click

    for table in (COMMANDS, BENCHES):
        for name, (target, _help) in table.items():
            module, attr = target.split(":")
            cmd = getattr(importlib.import_module(module), attr)
            assert isinstance(cmd, click.Command), name


def test_import_contracts_name_every_part_of_backend() -> None:
    """A new backend package cannot slip past the contracts: the domain and the offline worker
    must be forbidden from every backend part but the shared domain library (and core)."""
    import pkgutil
    import tomllib

    import backend

    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]
    contracts = {c["id"]: c for c in cfg["contracts"]}
    parts = {f"backend.{m.name}" for m in pkgutil.iter_modules(backend.__path__)}
    assert "backend.domain" in parts
    domain = set(contracts["domain-is-self-contained"]["forbidden_modules"])
    assert parts - {"backend.domain"} <= domain, parts - domain
    offline = set(contracts["offline-worker-only-through-domain"]["forbidden_modules"])
    assert parts - {"backend.domain", "backend.core"} <= offline, parts - offline
    assert {"duckdb", "sqlalchemy", "fastapi"} <= offline
    assert {"worker", "torch", "cv2"} <= set(
        contracts["backend-without-worker"]["forbidden_modules"]
    )
