"""`egocart bench placement`: the placement search's speed against its plain per-point lookups.

The search scores every candidate pose by looking up the plan's grids at every point of the piece
(``backend.domain.planfit``). The fast path gathers whole-cell offsets and takes the depth-scan
term only for poses the path term does not rule out; ``planfit.reference_costs`` switches back to
the plain lookups, so both run here side by side, on the same pieces, in the same process, and the
poses they choose are compared (they must be the same).

Pieces: by default drives up every aisle of the demo store seen from a turned frame of their own
(exact geometry, rendered depth; no SfM), each searched over the whole floor and chained from a
point near its start. With ``--data STORE --placement P.json`` (a file kept by `egocart bench
onboarding --keep`): every run of the file placed again from scratch with the product's rules,
as ``egocart map`` places it, and then the bench's admin stand-in clicking every piece left
waiting, each click followed by the chained search over its run (what the store page answers a
click with, less the HTTP).
"""

from __future__ import annotations

import contextlib
import copy
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click
import numpy as np

from backend.domain import planfit

Same = Callable[[], list[Any]]


Demo = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _demo_pieces() -> tuple[planfit.PlanGrids, list[Demo]]:
    """(grids, [(xy, uv, scan, true start, true first heading)]): one drive up each aisle of the
    demo store, turned and shifted into a frame of its own, with the depth scan its rendered
    frames give."""
    from worker.mapping.camera import Intrinsics
    from worker.mapping.placement import scan_points
    from worker.sim.paths import Planner, Track, drive_waypoints
    from worker.sim.render import Renderer
    from worker.sim.store import aisle_centre_x, build_demo_store

    spec = build_demo_store()
    planner, rend, cam = Planner(spec), Renderer(spec, 320, 240), Intrinsics()
    rng = np.random.default_rng(0)
    pieces = []
    for a in range(1, 7):
        x = aisle_centre_x(a)
        tr = Track()
        tr.start((x, 5.5), np.pi / 2)
        drive_waypoints(planner, tr, [(x, 12.0)], 0.8)
        smp = tr.sample(np.arange(0.05, tr.duration, 0.4))
        xy, uv = np.c_[smp["x"], smp["y"]], np.c_[smp["u"], smp["v"]]
        th = rng.uniform(-np.pi, np.pi)
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        lxy, luv = (xy - xy[0]) @ R.T + rng.uniform(-5, 5, 2), uv @ R.T
        depths: list[np.ndarray | None] = [
            rend.render(float(p[0]), float(p[1]), float(q[0]), float(q[1]))[1]
            for p, q in zip(xy, uv, strict=True)
        ]
        pieces.append((lxy, luv, scan_points(lxy, luv, depths, cam), xy[0], uv[0]))
    return planfit.PlanGrids.for_spec(spec), pieces


def _demo_cases(g: planfit.PlanGrids, pieces: list[Demo]) -> dict[str, Same]:
    def whole() -> list[Any]:
        return [
            planfit.search(g, xy, scan, None, 0.0, "search") for xy, _uv, scan, _s, _f in pieces
        ]

    def chained() -> list[Any]:
        out = []
        for xy, uv, scan, start, face in pieces:
            # as after a 2 s break: the anchor 0.5 m from the true start, heading within 35 deg
            at = (float(start[0]) + 0.3, float(start[1]) - 0.4)
            h = (float(np.arctan2(face[1], face[0])) + 0.2, 0.6)
            out.append(planfit.search(g, xy, scan, at, 3.0, "chain", h, uv[0]))
        return out

    return {"whole floor": whole, "chained (3 m)": chained}


def _file_cases(data: Path, placement: Path, runs: str) -> dict[str, Same]:
    from backend.domain.spec import StoreSpec
    from worker.mapping.bench import click_stand_in
    from worker.sim.truth import mapping_truth
    from worker.sweeps.chain_placement import only_runs, replace_doc

    spec = StoreSpec.load(data / "store.json")
    doc = only_runs(json.loads(placement.read_text()), runs)
    placed = replace_doc(spec, doc)  # what the clicks start from (the fast path's; same poses)
    truth = mapping_truth(data)

    def again() -> list[Any]:
        out = replace_doc(spec, doc)
        return [d.get("candidate") for d in out["pieces"]]

    def clicks() -> list[Any]:
        # the admin stand-in's clicks, each followed by the chained search over its run (what
        # POST .../points does after the fit): the poses every piece ends with
        out = copy.deepcopy(placed)
        click_stand_in(out, truth, spec, 0)
        return [d.get("placement") for d in out["pieces"]]

    waiting = sum(d["status"] != "placed" for d in placed["pieces"])
    return {
        f"{len(doc['pieces'])} pieces placed again": again,
        f"clicks ({waiting} pieces waiting)": clicks,
    }


def _same(a: list[Any], b: list[Any]) -> int:
    """How many of the two runs' chosen poses are the same (to 1e-9)."""

    def pose(p: Any) -> np.ndarray | None:
        if p is None:
            return None
        R, t = (p["R"], p["t"]) if isinstance(p, dict) else (p.R, p.t)
        return np.r_[np.ravel(R), np.ravel(t)]

    n = 0
    for x, y in zip(a, b, strict=True):
        px, py = pose(x), pose(y)
        n += (px is None and py is None) or (
            px is not None and py is not None and bool(np.allclose(px, py, atol=1e-9, rtol=0))
        )
    return n


@click.command("placement")
@click.option(
    "--data", type=click.Path(path_type=Path, file_okay=False, exists=True), default=None,
    help="A generated store (with --placement): its store.json.",
)  # fmt: skip
@click.option(
    "--placement", type=click.Path(path_type=Path, dir_okay=False, exists=True), default=None,
    help="A placement file kept by `egocart bench onboarding --keep`: place its runs again.",
)  # fmt: skip
@click.option("--runs", default="", help="With --placement: only these run ids.")
@click.option("--rounds", type=int, default=1, show_default=True)
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False), default=None)
def bench_placement(
    data: Path | None, placement: Path | None, runs: str, rounds: int, json_out: Path | None
) -> None:
    """Placement search: seconds with the fast cost path and with the plain per-point lookups, in
    the same run, and whether both choose the same poses."""
    if (data is None) != (placement is None):
        raise click.UsageError("--data and --placement go together")
    if data is not None and placement is not None:
        cases = _file_cases(data, placement, runs)
    else:
        cases = _demo_cases(*_demo_pieces())
    rows = []
    for name, fn in cases.items():
        times: dict[str, list[float]] = {"plain": [], "fast": []}
        res: dict[str, list[Any]] = {}
        for _ in range(max(1, rounds)):
            for impl in ("plain", "fast"):  # alternated, so drift in the machine hits both
                ctx = planfit.reference_costs() if impl == "plain" else contextlib.nullcontext()
                t0 = time.perf_counter()
                with ctx:
                    res[impl] = fn()
                times[impl].append(time.perf_counter() - t0)
        n = len(res["fast"])
        plain, fast = min(times["plain"]), min(times["fast"])
        row = {
            "case": name, "searches": n, "plain_s": round(plain, 3), "fast_s": round(fast, 3),
            "speedup": round(plain / fast, 2), "same_poses": _same(res["plain"], res["fast"]),
        }  # fmt: skip
        rows.append(row)
        click.echo(
            f"{name:<28} {n:4d} placements  plain {plain:7.2f} s  fast {fast:7.2f} s  "
            f"{plain / fast:5.1f}x  same poses {row['same_poses']}/{n}"
        )
    if json_out is not None:
        json_out.write_text(json.dumps({"rows": rows}, indent=1))
