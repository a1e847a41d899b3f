"""Pictures for the README: floor plan, zone map and a contact sheet of cart-camera frames.

Run: ``python -m worker.sim.showcase docs/images``
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from worker.sim.render import Conditions, Figure, Renderer
from worker.sim.store import build_demo_store, build_store, draw_floorplan, draw_zones

LAYOUT_SHOTS = [("egocart", 0), ("crosswise", 0), ("lshape", 0), ("random", 1), ("random", 4)]

# (caption, x, y, u, v, conditions)
SHOTS: list[tuple[str, float, float, float, float, Conditions]] = [
    ("aisle 1, north", 12.8, 6.0, 0.0, 1.0, Conditions()),
    ("aisle 1, same spot, east", 12.8, 6.0, 1.0, 0.0, Conditions()),
    ("aisle 1, same spot, south", 12.8, 6.0, 0.0, -1.0, Conditions()),
    ("aisle 3, north (look-alike)", 18.2, 6.0, 0.0, 1.0, Conditions()),
    ("produce hall", 5.4, 4.8, 0.3, 0.95, Conditions()),
    ("cross aisle, east", 11.0, 13.4, 1.0, 0.0, Conditions()),
    ("checkouts", 20.5, 4.4, -1.0, -0.25, Conditions()),
    ("short corridors", 27.6, 3.8, 0.0, -1.0, Conditions()),
    (
        "dim, warm light",
        12.8,
        6.0,
        0.0,
        1.0,
        Conditions(exposure=0.5, white_balance=(1.15, 1.0, 0.8), noise_sigma=6, seed=1),
    ),
    (
        "shoppers ahead",
        12.8,
        6.0,
        0.0,
        1.0,
        Conditions(
            occluders=(Figure(12.6, 8.2, 0.2, "shopper", 1), Figure(13.1, 10.5, 0.0, "cart"))
        ),
    ),
    ("turning fast", 12.8, 6.0, 0.7, 0.7, Conditions(turn_rate_rps=1.2, speed_mps=1.0)),
    ("rearranged shelves", 12.8, 6.0, 1.0, 0.0, Conditions(rearranged=0.35)),
]


def contact_sheet(cols: int = 4) -> np.ndarray:
    """Frames from several places and headings (and conditions), captioned, as one RGB image."""
    r = Renderer(build_demo_store(), 320, 240)
    tiles = []
    for caption, x, y, u, v, cond in SHOTS:
        rgb, _d = r.render(x, y, u, v, cond)
        tile = np.ascontiguousarray(rgb[..., ::-1])
        cv2.rectangle(tile, (0, 0), (320, 18), (0, 0, 0), -1)
        cv2.putText(
            tile, caption, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA
        )
        tiles.append(tile[..., ::-1])
    rows = [np.concatenate(tiles[i : i + cols], axis=1) for i in range(0, len(tiles), cols)]
    return np.concatenate(rows, axis=0)


def layouts_sheet(ppm: int = 10) -> np.ndarray:
    """Floor plan above zone map of each layout in LAYOUT_SHOTS, captioned, side by side (RGB)."""
    cols = []
    for name, seed in LAYOUT_SHOTS:
        spec, _d = build_store(name, seed)
        plan = np.asarray(draw_floorplan(spec, ppm))
        zones = np.asarray(draw_zones(spec, ppm))
        w = plan.shape[1]
        cap = np.full((22, w, 3), 255, np.uint8)
        label = name if name != "random" else f"random --seed {seed}"
        cv2.putText(cap, label, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        gap = np.full((6, w, 3), 255, np.uint8)
        cols.append(np.concatenate([cap, plan, gap, zones], axis=0))
    h = max(c.shape[0] for c in cols)
    padded = []
    for c in cols:
        pad = np.full((h - c.shape[0], c.shape[1], 3), 255, np.uint8)
        padded += [np.concatenate([c, pad], axis=0), np.full((h, 10, 3), 255, np.uint8)]
    return np.concatenate(padded[:-1], axis=1)


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    spec = build_demo_store()
    draw_floorplan(spec).save(out / "floorplan.png")
    draw_zones(spec).save(out / "zones.png")
    cv2.imwrite(str(out / "contact_sheet.png"), contact_sheet()[..., ::-1])
    cv2.imwrite(str(out / "layouts.png"), layouts_sheet()[..., ::-1])


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/images"))
