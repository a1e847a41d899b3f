"""The per-layout localization table (README, docs/demo-store-layouts.md) from the JSON files
that `worker/sim/measure_layouts.sh OUT_ROOT` writes: python -m worker.sim.layout_table OUT_ROOT.

Held-out shopper sessions first (dwell error mean and worst, zone accuracy, position error),
then the nominal test runs' smoother row (Table 6.2 style) and the out-of-store rows."""

from __future__ import annotations

import json
import sys
from pathlib import Path


def rows(root: Path) -> list[dict[str, object]]:
    out = []
    for d in sorted(p for p in root.iterdir() if (p / "bench.json").is_file()):
        b = json.loads((d / "bench.json").read_text())
        sess = b["sessions"]["sessions"]
        sm = next(r for r in b["conditions"]["nominal"]["rows"] if "smoother" in r["method"])
        ood = b.get("ood") or {}
        other = next((r for r in ood.get("rows", []) if r["input"] == "other layout"), None)
        out.append(
            {
                "layout": d.name,
                "sessions": len(sess),
                "dwell_mean": sum(s["dwell_error_pct"] for s in sess) / len(sess),
                "dwell_worst": max(s["dwell_error_pct"] for s in sess),
                "zone_min": min(s["zone_acc_pct"] for s in sess),
                "zone_max": max(s["zone_acc_pct"] for s in sess),
                "pos_worst": max(s["pos_mean_m"] for s in sess),
                "ready": sum(s["verdict"] == "ready" for s in sess),
                "runs_pos": sm["pos_mean_m"],
                "runs_zone": sm["zone_acc_pct"],
                "other_flagged": other["flagged_pct"] if other else None,
                "other_verdict": other["verdict"] if other else None,
                "own_flagged": ood.get("own_false_alarm_pct"),
            }
        )
    return out


def markdown(rs: list[dict[str, object]], reference: str = "egocart") -> str:
    ref = next((r for r in rs if r["layout"] == reference), None)
    head = (
        "| layout | held-out sessions | dwell error mean / worst (%) | vs egocart | zone acc (%) "
        "| worst session pos (m) | test runs: smoother pos / zone | another layout: flagged, "
        "verdict | own test-run frames flagged |\n|---|---:|---:|---:|---:|---:|---:|---|---:|"
    )
    lines = [head]
    for r in rs:
        ratio = f"{r['dwell_mean'] / ref['dwell_mean']:.2f}x" if ref else "—"  # type: ignore[operator]
        other = (
            f"{r['other_flagged']:.0f} %, {r['other_verdict']}"
            if r["other_flagged"] is not None
            else "—"
        )
        own = f"{r['own_flagged']:.1f} %" if r["own_flagged"] is not None else "—"
        lines.append(
            f"| {r['layout']} | {r['sessions']} ({r['ready']} ready) | {r['dwell_mean']:.1f} / "
            f"{r['dwell_worst']:.1f} | {ratio} | {r['zone_min']:.1f}-{r['zone_max']:.1f} | "
            f"{r['pos_worst']:.2f} | {r['runs_pos']:.2f} m / {r['runs_zone']:.1f} % | {other} "
            f"| {own} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown(rows(Path(sys.argv[1]))))
