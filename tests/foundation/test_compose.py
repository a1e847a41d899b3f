"""docker-compose.yml cannot run here (no Docker engine), so check it against the code."""

from __future__ import annotations

from pathlib import Path

import yaml
from click.testing import CliRunner

from backend.cli import main
from backend.core.settings import Settings

REPO = Path(__file__).resolve().parents[2]


def _compose() -> dict:  # type: ignore[type-arg]
    return yaml.safe_load((REPO / "docker-compose.yml").read_text())


def test_every_env_var_is_a_setting() -> None:
    fields = {f"EGOCART_{name.upper()}" for name in Settings.model_fields} | {"DATABASE_URL"}
    services = _compose()["services"]
    for name in ("api", "worker"):
        env = services[name]["environment"]
        assert set(env) <= fields, set(env) - fields
        assert env["DATABASE_URL"].startswith("postgresql://")
    s = Settings(database_url=services["api"]["environment"]["DATABASE_URL"])
    assert s.sqlalchemy_url.startswith("postgresql+psycopg://")


def test_service_commands_are_real_cli_commands() -> None:
    services = _compose()["services"]
    for name in ("api", "worker"):
        cmd = services[name]["command"]
        assert cmd[0] == "egocart"
        result = CliRunner().invoke(main, [*cmd[1:2], "--help"])
        assert result.exit_code == 0, result.output
        for opt in cmd[2:]:
            if opt.startswith("--"):
                assert opt in result.output, (name, opt)
    assert "container_name" not in services["worker"], "workers must scale with --scale worker=N"
    assert services["worker"]["volumes"] == services["api"]["volumes"], "one shared data volume"
    assert services["postgres"]["healthcheck"]
