"""The demo supermarket: an EgoCart-like layout (thesis chapter 4) as a StoreSpec, plus its images.

34 m x 23 m (782 m²), 16 zones: 14 aisles in two blocks of seven, one open area (fresh produce,
entrance and checkouts) and one marginal area of short corridors. Gondolas are modelled as two
back-to-back half shelves so each side carries the department of the aisle it faces.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from backend.domain.spec import ImageRef, Obstacle, StoreSpec, Zone
from worker.sim import geometry

WIDTH_M = 34.0
HEIGHT_M = 23.0
WALL_M = 0.2
CEILING_M = 3.2
PLAN_PPM = 20  # floor plan / zone map pixels per metre

# Gondola blocks: x of the first gondola, pitch (gondola + aisle), gondola depth.
GONDOLA_X0 = 11.0
GONDOLA_DEPTH = 0.9
AISLE_WIDTH = 1.8
PITCH = GONDOLA_DEPTH + AISLE_WIDTH
BLOCKS = ((5.0, 12.4), (14.4, 20.8))  # y extents of the lower and upper gondola blocks
WALL_SHELF_SPLIT_Y = 13.4  # right-wall shelves: lower block's departments below, upper above
# Zone borders lie on shelf lines, never down the middle of a walkway: a border along a walkway's
# centre line makes even the ground-truth zone flip with a few centimetres of the cart's path.
# The front walkway (checkouts to the aisle mouths) belongs to the front strip, the cross aisle to
# the lower block's aisles; each aisle zone spans gondola centre to gondola centre.
FRONT_Y = BLOCKS[0][0]  # front strip (entrance, checkouts, marginal area) below the aisle mouths
ZONE_SPLIT_Y = BLOCKS[1][0]  # lower aisle zones (with the cross aisle) below, upper above
OPEN_X = 10.5  # open area left of this

# id, zone name, department, colour (a qualitative palette in the spirit of thesis figure 4.4)
ZONES: list[tuple[int, str, str, str]] = [
    (0, "Open area: fresh produce, entrance, checkouts", "produce", "#2ca02c"),
    (1, "Aisle 1", "bakery", "#ff7f0e"),
    (2, "Aisle 2", "dairy", "#1f77b4"),
    (3, "Aisle 3", "cheese & deli", "#aec7e8"),
    (4, "Aisle 4", "meat & fish", "#d62728"),
    (5, "Aisle 5", "frozen", "#17becf"),
    (6, "Aisle 6", "beverages", "#9467bd"),
    (7, "Aisle 7", "wine & beer", "#8c564b"),
    (8, "Aisle 8", "snacks & sweets", "#e377c2"),
    (9, "Aisle 9", "breakfast", "#bcbd22"),
    (10, "Aisle 10", "pasta & rice", "#ffbb78"),
    (11, "Aisle 11", "canned goods", "#98df8a"),
    (12, "Aisle 12", "household", "#7f7f7f"),
    (13, "Aisle 13", "personal care", "#f7b6d2"),
    (14, "Aisle 14", "baby & pets", "#c5b0d5"),
    (15, "Marginal area: short corridors", "seasonal", "#ff9896"),
]

# Departments that share product families (and so shelf modules): the thesis' "similar products
# in different aisles".
FAMILY: dict[str, str] = {
    "produce": "fresh",
    "bakery": "fresh",
    "meat & fish": "fresh",
    "dairy": "chilled",
    "cheese & deli": "chilled",
    "frozen": "chilled",
    "beverages": "drinks",
    "wine & beer": "drinks",
    "snacks & sweets": "dry",
    "breakfast": "dry",
    "pasta & rice": "dry",
    "canned goods": "dry",
    "household": "nonfood",
    "personal care": "nonfood",
    "baby & pets": "nonfood",
    "seasonal": "nonfood",
    # departments of the parametric layouts (worker/sim/layouts.py) only
    "organic": "fresh",
    "ready meals": "chilled",
    "coffee & tea": "drinks",
    "spices & sauces": "dry",
    "kitchenware": "nonfood",
}

CHECKOUT_X = (5.0, 7.4, 9.8, 12.2, 14.6, 17.0)
CHECKOUT_W = 0.7
CHECKOUT_Y = (1.4, 3.0)
ENTRANCE = (1.4, 0.9)
EXIT = (3.6, 0.9)


def _rect(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float]]:
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def aisle_centre_x(col: int) -> float:
    """x of the centreline of aisle column ``col`` (0..6) in either block."""
    return GONDOLA_X0 + PITCH * col + GONDOLA_DEPTH + AISLE_WIDTH / 2


def zone_for_aisle(block: int, col: int) -> int:
    """Zone id of the aisle in ``block`` (0 lower, 1 upper) and column ``col`` (0..6)."""
    return 1 + 7 * block + col


def _zones() -> list[Zone]:
    polys: dict[int, list[tuple[float, float]]] = {
        0: [
            (0.0, 0.0),
            (22.0, 0.0),
            (22.0, FRONT_Y),
            (OPEN_X, FRONT_Y),
            (OPEN_X, HEIGHT_M),
            (0.0, HEIGHT_M),
        ],
        15: _rect(22.0, 0.0, WIDTH_M, FRONT_Y),
    }
    for block, (y0, y1) in enumerate(((FRONT_Y, ZONE_SPLIT_Y), (ZONE_SPLIT_Y, HEIGHT_M))):
        for col in range(7):
            x0 = OPEN_X if col == 0 else GONDOLA_X0 + PITCH * col + GONDOLA_DEPTH / 2
            x1 = WIDTH_M if col == 6 else GONDOLA_X0 + PITCH * (col + 1) + GONDOLA_DEPTH / 2
            polys[zone_for_aisle(block, col)] = _rect(x0, y0, x1, y1)
    return [
        Zone(id=i, name=name, department=dept, color=color, polygon=polys[i])
        for i, name, dept, color in ZONES
    ]


def _obstacles() -> list[Obstacle]:
    obs: list[Obstacle] = []
    w, h, t = WIDTH_M, HEIGHT_M, WALL_M
    for poly in (
        _rect(0, 0, w, t),
        _rect(0, h - t, w, h),
        _rect(0, t, t, h - t),
        _rect(w - t, t, w, h - t),
    ):
        obs.append(Obstacle(kind="wall", polygon=poly, height_m=CEILING_M))
    dept = {i: d for i, _n, d, _c in ZONES}
    half = GONDOLA_DEPTH / 2
    for block, (y0, y1) in enumerate(BLOCKS):
        for g in range(8):
            x = GONDOLA_X0 + PITCH * g
            # left half faces aisle g-1 (or the open area), right half faces aisle g
            left_dept = dept[zone_for_aisle(block, max(g - 1, 0))] if g > 0 else "bakery"
            right_dept = dept[zone_for_aisle(block, min(g, 6))]
            obs.append(
                Obstacle(
                    kind="shelf",
                    polygon=_rect(x, y0, x + half, y1),
                    height_m=1.8,
                    department=left_dept,
                )
            )
            obs.append(
                Obstacle(
                    kind="shelf",
                    polygon=_rect(x + half, y0, x + GONDOLA_DEPTH, y1),
                    height_m=1.8,
                    department=right_dept,
                )
            )
    # wall shelves: right wall (per block), top wall (per upper aisle), produce coolers on the left
    for block, (y0, y1) in enumerate(
        ((BLOCKS[0][0], WALL_SHELF_SPLIT_Y), (WALL_SHELF_SPLIT_Y, h - t - 0.6))
    ):
        obs.append(
            Obstacle(
                kind="shelf",
                polygon=_rect(w - t - 0.6, y0, w - t, y1),
                height_m=2.0,
                department=dept[zone_for_aisle(block, 6)],
            )
        )
    for col in range(7):
        x0 = GONDOLA_X0 if col == 0 else GONDOLA_X0 + PITCH * col + half
        x1 = w - t if col == 6 else GONDOLA_X0 + PITCH * (col + 1) + half
        obs.append(
            Obstacle(
                kind="shelf",
                polygon=_rect(x0, h - t - 0.6, x1, h - t),
                height_m=2.0,
                department=dept[zone_for_aisle(1, col)],
            )
        )
    obs.append(
        Obstacle(
            kind="shelf", polygon=_rect(t, 5.0, t + 0.6, h - t), height_m=1.6, department="produce"
        )
    )
    obs.append(
        Obstacle(
            kind="shelf",
            polygon=_rect(t + 0.6, h - t - 0.6, OPEN_X - 0.5, h - t),
            height_m=2.0,
            department="bakery",
        )
    )
    for cx in (2.8, 5.4, 8.0):
        for cy in (7.4, 10.7, 14.0, 17.3):
            obs.append(
                Obstacle(
                    kind="shelf",
                    polygon=_rect(cx - 0.7, cy - 0.6, cx + 0.7, cy + 0.6),
                    height_m=0.9,
                    department="produce",
                )
            )
    for x in CHECKOUT_X:
        obs.append(
            Obstacle(
                kind="checkout",
                polygon=_rect(x, CHECKOUT_Y[0], x + CHECKOUT_W, CHECKOUT_Y[1]),
                height_m=0.95,
            )
        )
    # marginal area: a partition and four short shelves forming short dead-end corridors
    for x in (22.0, 24.4, 26.8, 29.2, 31.6):
        obs.append(
            Obstacle(
                kind="shelf", polygon=_rect(x, t, x + 0.6, 2.8), height_m=1.5, department="seasonal"
            )
        )
    return obs


def checkout_lanes() -> list[float]:
    """x of each checkout lane's centreline (the lane right of each counter)."""
    lanes = [x + CHECKOUT_W + 0.85 for x in CHECKOUT_X]
    return lanes


def build_demo_store(slug: str = "demo") -> StoreSpec:
    """The demo store's StoreSpec (geometry only; image refs are added by `write_store_files`)."""
    return StoreSpec(
        slug=slug,
        name="EgoCart demo supermarket",
        width_m=WIDTH_M,
        height_m=HEIGHT_M,
        obstacles=_obstacles(),
        zones=_zones(),
        entrance=ENTRANCE,
        exit=EXIT,
        checkouts=[(x, 2.2) for x in checkout_lanes()],
        camera_height_m=1.0,
    )


def egocart_description() -> dict[str, object]:
    """What store.json records about the hand-made EgoCart-like layout."""
    return {
        "name": "egocart",
        "family": "hand-made",
        "params": {
            "orientation": "vertical",
            "blocks": 2,
            "aisles": 7,
            "aisle_width_m": AISLE_WIDTH,
            "open_width_m": OPEN_X,
            "produce_side": "left",
            "checkouts": len(CHECKOUT_X),
            "notch": False,
        },
        "width_m": WIDTH_M,
        "height_m": HEIGHT_M,
        "zones": len(ZONES),
        "departments": [d for _i, _n, d, _c in ZONES[1:-1]],
    }


def build_store(layout: str = "egocart", seed: int = 0) -> tuple[StoreSpec, dict[str, object]]:
    """StoreSpec and layout description of ``layout`` (egocart, a named parametric layout, or
    random: a plan drawn from the family with ``seed``)."""
    if layout == "egocart":
        return build_demo_store(), egocart_description()
    from worker.sim import layouts

    params = layouts.params_for(layout, seed)
    slug = f"demo-random-{seed}" if layout == "random" else None
    return layouts.build_layout(params, slug)


def plan_transform(spec: StoreSpec, ppm: int = PLAN_PPM) -> list[list[float]]:
    """pixel_to_metre for a top-down image: integer (col, row) are pixel centres."""
    return [[1.0 / ppm, 0.0, 0.5 / ppm], [0.0, -1.0 / ppm, spec.height_m - 0.5 / ppm]]


def _to_px(spec: StoreSpec, poly: list[tuple[float, float]], ppm: int) -> list[tuple[float, float]]:
    return [(x * ppm - 0.5, (spec.height_m - y) * ppm - 0.5) for x, y in poly]


def _hex(c: str) -> tuple[int, int, int]:
    return int(c[1:3], 16), int(c[3:5], 16), int(c[5:7], 16)


def draw_floorplan(spec: StoreSpec, ppm: int = PLAN_PPM) -> Image.Image:
    """Top-down plan: floor, shelves tinted by department, walls, checkouts, entrance and exit."""
    w, h = round(spec.width_m * ppm), round(spec.height_m * ppm)
    img = Image.new("RGB", (w, h), (236, 233, 226))
    d = ImageDraw.Draw(img)
    dept_color = {z.department: _hex(z.color) for z in spec.zones}
    for ob in spec.obstacles:
        poly = _to_px(spec, ob.polygon, ppm)
        if ob.kind == "wall":
            d.polygon(poly, fill=(40, 40, 40))
        elif ob.kind == "checkout":
            d.polygon(poly, fill=(90, 90, 100), outline=(20, 20, 20))
        else:
            c = dept_color.get(ob.department or "", (150, 150, 150))
            d.polygon(poly, fill=tuple(int(v * 0.75) for v in c), outline=(30, 30, 30))
    for pt, col in ((spec.entrance, (0, 160, 0)), (spec.exit, (200, 0, 0))):
        if pt is not None:
            cx, cy = _to_px(spec, [pt], ppm)[0]
            d.ellipse([cx - 6, cy - 6, cx + 6, cy + 6], fill=col)
    for pt in spec.checkouts:
        cx, cy = _to_px(spec, [pt], ppm)[0]
        d.rectangle([cx - 3, cy - 3, cx + 3, cy + 3], fill=(255, 215, 0))
    return img


def draw_zones(spec: StoreSpec, ppm: int = PLAN_PPM) -> Image.Image:
    """The class map: each pixel filled with its zone's colour; obstacles darkened in that hue."""
    w, h = round(spec.width_m * ppm), round(spec.height_m * ppm)
    cols = np.arange(w)
    rows = np.arange(h)
    gx, gy = np.meshgrid((cols + 0.5) / ppm, spec.height_m - (rows + 0.5) / ppm)
    zid = geometry.zone_of(spec, gx, gy)
    lut = np.zeros((len(spec.zones) + 1, 3), dtype=np.uint8)
    for z in spec.zones:
        lut[z.id] = _hex(z.color)
    lut[-1] = (255, 255, 255)
    rgb = lut[zid].astype(np.float32)
    occ = geometry.blocked(spec, gx, gy)
    rgb[occ] *= 0.45
    return Image.fromarray(rgb.astype(np.uint8))


def write_store_files(
    spec: StoreSpec, out: Path, ppm: int = PLAN_PPM, layout: dict[str, object] | None = None
) -> StoreSpec:
    """Write floorplan.png, zones.png and store.json into ``out``; returns the spec with image refs.

    ``layout`` (name and parameters of the plan) is kept in store.json under "layout"; StoreSpec
    ignores the key when loading, so the file stays a valid store.json."""
    out.mkdir(parents=True, exist_ok=True)
    plan, zones = draw_floorplan(spec, ppm), draw_zones(spec, ppm)
    plan.save(out / "floorplan.png", optimize=False)
    zones.save(out / "zones.png", optimize=False)
    tf = plan_transform(spec, ppm)
    spec = spec.model_copy(
        update={
            "floorplan": ImageRef(
                file="floorplan.png", width_px=plan.width, height_px=plan.height, pixel_to_metre=tf
            ),
            "zones_image": ImageRef(
                file="zones.png", width_px=zones.width, height_px=zones.height, pixel_to_metre=tf
            ),
        }
    )
    spec.dump(out / "store.json")
    if layout is not None:
        doc = json.loads((out / "store.json").read_text())
        doc["layout"] = layout
        (out / "store.json").write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    return spec


def occupancy_grid(spec: StoreSpec, cell_m: float = 0.1, margin_m: float = 0.0) -> np.ndarray:
    """Bool raster of blocked cells (see `worker.sim.geometry` for the [iy, ix] convention)."""
    return geometry.occupancy_grid(spec, cell_m, margin_m)
