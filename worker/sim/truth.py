"""Hidden ground truth of a generated store's mapping videos, for evaluation only.

The mapping folder holds no poses (onboarding must work without them). A bench that scores the
labels `egocart map` made needs the true pose of every mapping video frame, so this module plans
the store's training runs again from ``manifest.json`` (preset, seed, layout) exactly as the
generator did, without rendering anything, and samples each run where its video frames lie.
Nothing on the product's mapping path may import it (`tests/mapping` checks that no pose is read).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from worker.sim import routes
from worker.sim.paths import Planner
from worker.sim.presets import PRESETS
from worker.sim.store import build_store
from worker.sim.writers import MAPPING_FPS


def mapping_truth(store_dir: Path) -> dict[str, dict[str, np.ndarray]]:
    """{run_id: {"t", "x", "y", "u", "v"}} at every frame of ``mapping/<run_id>.mp4``."""
    from worker.sim.generate import TOUR_CLEARANCE_M, _runs, _trips

    man = json.loads((Path(store_dir) / "manifest.json").read_text())
    preset, seed = PRESETS[str(man["preset"])], int(man["seed"])
    layout = str(man["layout"]["name"])
    spec, _desc = build_store(layout, seed)
    planner = Planner(spec, clearance_m=TOUR_CLEARANCE_M, smooth_margin_m=0.3)
    tracks = _runs(planner, spec, preset, seed, "train", routes.tours_for(layout, seed))
    tracks += [(rid, tr) for rid, tr, _t in _trips(spec, preset, seed, "train")]
    out: dict[str, dict[str, np.ndarray]] = {}
    for rid, tr in tracks:
        times = np.arange(0.0, tr.duration, 1.0 / MAPPING_FPS)
        smp = tr.sample(times)
        out[rid] = {"t": times, **{k: np.asarray(smp[k], float) for k in ("x", "y", "u", "v")}}
    return out
