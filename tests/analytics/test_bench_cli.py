"""`egocart bench analytics` runs end to end on a small input and checks DuckDB against pandas."""

from __future__ import annotations

from click.testing import CliRunner

from backend.cli import main


def test_bench_analytics_prints_every_endpoint_and_agrees_with_pandas(tmp_path) -> None:  # type: ignore[no-untyped-def]
    result = CliRunner().invoke(
        main,
        [
            "bench",
            "analytics",
            "--points",
            "20000",
            "--session-s",
            "600",
            "--repeats",
            "2",
            "--pandas-repeats",
            "1",
            "--markdown",
            "--workdir",
            str(tmp_path),
        ],
    )
    assert result.exit_code == 0, result.output
    assert "agree on dwell and transitions: yes" in result.output
    for name in ("dwell", "transitions", "heatmap occupancy 1 m", "occupancy", "stops", "compare"):
        assert f"| {name} |" in result.output
    assert list(tmp_path.iterdir()) == []  # generated files are cleaned up
