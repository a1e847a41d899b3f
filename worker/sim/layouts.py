"""A small parametric family of supermarket layouts besides the hand-made EgoCart-like one.

A layout is described by a few numbers (`LayoutParams`): aisle orientation (vertical aisles run
front to back, horizontal ones left to right), gondola blocks and aisles per block, aisle length and
width, the width of the open produce area and which side it is on, the number of checkouts and
where they start, and an optional notch that makes the floor an L (a wall block over the back of the
produce area). `Layout` turns the numbers into a StoreSpec and into tour routes (every aisle both
ways at a lateral offset, the walkways, the produce lanes, the marginal corridors, a checkout lane).

Everything is first laid out with the produce area on the left ("canonical frame") and mirrored
(x -> width - x) when it is on the right. The front of the store (entrance, exit, checkouts, the
marginal area of short corridors) is always along y = 0.

Zone rules (the reasons are in docs/demo-store-layouts.md): every zone border lies on a shelf line
(a gondola's centre line or end line), never down the middle of a walkway; walkways belong to one
zone across their width: the front walkway to the front strip, a cross aisle to the aisles before it,
the back/side corridor to the last aisle(s).
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass, replace

from backend.domain.spec import Obstacle, StoreSpec, Zone
from worker.sim import routes
from worker.sim.paths import Pt
from worker.sim.textures import rng_for

WALL = 0.2
DEPTH = 0.9  # gondola depth (two back-to-back half shelves)
FRONT_Y = 5.0  # front strip (entrance, checkouts, marginal area) below this
CROSS = 2.0  # cross aisle between two blocks
BACK = 2.4  # corridor between the last gondola and the wall shelves (passes + an outer lane)
WALL_SHELF = 0.6
CHECKOUT_W = 0.7
CHECKOUT_Y = (1.4, 3.0)
CHECKOUT_PITCH = 2.4
ENTRANCE = (1.4, 0.9)
EXIT = (3.6, 0.9)
NOTCH_LANE = 1.5  # the notch leaves this much open floor beside the first gondola / aisle mouths

# Aisle departments by product family, in an order where neighbours share families (look-alike
# aisles: the same shelf modules appear in every aisle of a family).
FAMILIES: dict[str, list[str]] = {
    "fresh": ["bakery", "meat & fish", "organic"],
    "chilled": ["dairy", "cheese & deli", "frozen", "ready meals"],
    "drinks": ["beverages", "wine & beer", "coffee & tea"],
    "dry": ["snacks & sweets", "breakfast", "pasta & rice", "canned goods", "spices & sauces"],
    "nonfood": ["household", "personal care", "baby & pets", "kitchenware"],
}
PALETTE = [  # tab20, zone 0 green and the marginal area pink as in the EgoCart layout
    "#ff7f0e",
    "#1f77b4",
    "#aec7e8",
    "#d62728",
    "#17becf",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#bcbd22",
    "#ffbb78",
    "#98df8a",
    "#7f7f7f",
    "#f7b6d2",
    "#c5b0d5",
    "#c49c94",
    "#dbdb8d",
    "#9edae5",
    "#c7c7c7",
]
OPEN_COLOR, MARGINAL_COLOR = "#2ca02c", "#ff9896"


@dataclass(frozen=True)
class LayoutParams:
    """The numbers that make one layout (recorded in store.json and manifest.json)."""

    name: str
    orientation: str  # "vertical" (aisles front to back) or "horizontal" (left to right)
    blocks: int  # 1 or 2 gondola blocks (two are separated by a cross aisle)
    aisles: int  # aisles per block
    aisle_length_m: float
    aisle_width_m: float
    open_width_m: float  # the open produce area's width
    produce_side: str  # "left" or "right"
    checkouts: int
    checkout_shift_m: float  # first counter this far right of x = 5 m (canonical frame)
    notch: bool  # L-shaped floor: a wall block over the back of the produce area
    department_seed: int = 0  # order of the aisle departments

    def validate(self) -> None:
        if self.orientation not in ("vertical", "horizontal"):
            raise ValueError(
                f"orientation must be vertical or horizontal, not {self.orientation!r}"
            )
        if self.produce_side not in ("left", "right"):
            raise ValueError(f"produce_side must be left or right, not {self.produce_side!r}")
        if self.blocks not in (1, 2):
            raise ValueError("blocks must be 1 or 2")
        n = self.blocks * self.aisles
        if not 10 <= n <= 18:
            raise ValueError(f"{n} aisles: a layout has 12-20 zones, so 10-18 aisles")
        if not 1.7 <= self.aisle_width_m <= 2.4:
            raise ValueError("aisle width must be 1.7-2.4 m")
        if not 8.0 <= self.open_width_m <= 12.0:
            raise ValueError("open area width must be 8-12 m")
        if not 5.0 <= self.aisle_length_m <= 16.0:
            raise ValueError("aisle length must be 5-16 m")


NAMED: dict[str, LayoutParams] = {
    # horizontal aisles in two blocks side by side, produce on the right
    "crosswise": LayoutParams(
        "crosswise", "horizontal", 2, 6, 8.0, 1.9, 9.0, "right", 5, 0.0, False, 1
    ),
    # L-shaped floor, vertical aisles in two blocks, produce on the right, wider aisles
    "lshape": LayoutParams("lshape", "vertical", 2, 6, 7.0, 2.0, 10.0, "right", 5, 1.2, True, 2),
}
LAYOUT_NAMES = ("egocart", *NAMED, "random")


def random_params(seed: int) -> LayoutParams:
    """A plan drawn from the family (same seed, same plan)."""
    rng = rng_for("layout", seed)
    orientation = str(rng.choice(["vertical", "horizontal"]))
    blocks = int(rng.integers(1, 3))
    aisles = int(rng.integers(10, 13)) if blocks == 1 else int(rng.integers(5, 9))
    length = float(rng.uniform(9.0, 14.0) if blocks == 1 else rng.uniform(6.0, 9.5))
    p = LayoutParams(
        name="random",
        orientation=orientation,
        blocks=blocks,
        aisles=aisles,
        aisle_length_m=round(length, 1),
        aisle_width_m=round(float(rng.uniform(1.7, 2.2)), 2),
        open_width_m=round(float(rng.uniform(8.0, 11.5)), 1),
        produce_side=str(rng.choice(["left", "right"])),
        checkouts=int(rng.integers(4, 7)),
        checkout_shift_m=round(float(rng.uniform(0.0, 3.0)), 1),
        notch=bool(rng.random() < 0.5),
        department_seed=int(rng.integers(1000)),
    )
    # a narrow store (short horizontal aisles) has room for fewer checkouts beside the marginal
    # area: fewer counters, then no shift, then longer aisles, until the front fits
    for _ in range(40):
        try:
            Layout(p)
            return p
        except ValueError:
            if p.checkouts > 3:
                p = replace(p, checkouts=p.checkouts - 1)
            elif p.checkout_shift_m > 0:
                p = replace(p, checkout_shift_m=0.0)
            else:
                p = replace(p, aisle_length_m=round(p.aisle_length_m + 0.5, 1))
    raise ValueError(f"no plan fits for seed {seed}")  # pragma: no cover


def params_for(name: str, seed: int = 0) -> LayoutParams:
    """The parameters of a named layout, or a random one drawn with ``seed``."""
    if name == "random":
        return random_params(seed)
    if name not in NAMED:
        raise ValueError(f"unknown layout {name!r}; choose one of {', '.join(LAYOUT_NAMES)}")
    return NAMED[name]


def _rect(x0: float, y0: float, x1: float, y1: float) -> list[Pt]:
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def _r(v: float) -> float:
    return round(float(v), 4)


def aisle_departments(n: int, seed: int) -> list[str]:
    """``n`` aisle departments, families kept together so neighbouring aisles look alike."""
    rng = rng_for("departments", seed)
    fams = list(FAMILIES)
    order = [fams[i] for i in rng.permutation(len(fams))]
    out: list[str] = []
    for f in order:
        ds = FAMILIES[f]
        out += [ds[i] for i in rng.permutation(len(ds))]
    return out[:n]


class Layout:
    """Geometry and routes of one parametric layout."""

    def __init__(self, p: LayoutParams) -> None:
        p.validate()
        self.p = p
        self.vertical = p.orientation == "vertical"
        self.pitch = DEPTH + p.aisle_width_m
        self.gx0 = p.open_width_m + 0.5  # first gondola (vertical) / gondola left ends (horizontal)
        n, L = p.aisles, p.aisle_length_m
        starts = [0.0] if p.blocks == 1 else [0.0, L + CROSS]
        if self.vertical:
            self.block_ext = [(FRONT_Y + s, FRONT_Y + s + L) for s in starts]
            self.height = self.block_ext[-1][1] + BACK + WALL_SHELF + WALL
            self.width = self.gx0 + self.pitch * n + DEPTH + BACK + WALL_SHELF + WALL
        else:
            self.block_ext = [(self.gx0 + s, self.gx0 + s + L) for s in starts]
            self.width = self.block_ext[-1][1] + BACK + WALL_SHELF + WALL
            self.height = FRONT_Y + self.pitch * n + DEPTH + BACK + WALL_SHELF + WALL
        self.width, self.height = round(self.width, 2), round(self.height, 2)
        self.notch_h = round(0.4 * self.height, 1) if p.notch else 0.0
        self.notch_x = p.open_width_m - NOTCH_LANE
        # inner face of the open area's back boundary (the outer wall or the notch block)
        self.open_top = self.height - WALL if not p.notch else self.height - self.notch_h
        self.depts = aisle_departments(p.blocks * n, p.department_seed)
        # checkouts and the marginal area along the front
        self.checkout_x = [
            5.0 + p.checkout_shift_m + CHECKOUT_PITCH * i for i in range(p.checkouts)
        ]
        self.lanes = [x + CHECKOUT_W + 0.85 for x in self.checkout_x]
        self.marginal_x0 = self.lanes[-1] + 2.0
        if self.width - WALL - self.marginal_x0 < 4.0:
            raise ValueError(
                f"{p.checkouts} checkouts leave no room for the marginal area in a "
                f"{self.width:.1f} m wide store"
            )
        self.marginal_shelves = []
        x = self.marginal_x0
        while x + 0.6 + 1.6 <= self.width - WALL:
            self.marginal_shelves.append(x)
            x += 2.4
        xs = [*self.marginal_shelves, self.width - WALL]
        self.marginal_corridors = [
            (a + 0.6 + b) / 2 for a, b in itertools.pairwise(xs) if b - a - 0.6 >= 1.4
        ]
        # produce tables and the lanes between them (canonical frame)
        self.table_x = []
        cx = 2.8
        while cx + 0.7 <= p.open_width_m - 1.8:
            self.table_x.append(cx)
            cx += 2.6
        self.table_y = []
        cy = FRONT_Y + 2.4
        while cy + 0.6 <= self.open_top - WALL_SHELF - 1.8:
            self.table_y.append(cy)
            cy += 3.3
        edges = [WALL + 0.6] + [v for c in self.table_x for v in (c - 0.7, c + 0.7)] + [self.gx0]
        self.produce_lanes = [(edges[i] + edges[i + 1]) / 2 for i in range(0, len(edges), 2)]

    # --- ids ---------------------------------------------------------------------------------

    def zone_for_aisle(self, block: int, col: int) -> int:
        return 1 + self.p.aisles * block + col

    @property
    def marginal_zone(self) -> int:
        return 1 + self.p.aisles * self.p.blocks

    # --- frame -------------------------------------------------------------------------------

    def _mx(self, x: float) -> float:
        return _r(self.width - x) if self.p.produce_side == "right" else _r(x)

    def _pt(self, p: Pt) -> Pt:
        return (self._mx(p[0]), _r(p[1]))

    def _poly(self, poly: list[Pt]) -> list[Pt]:
        out = [self._pt(q) for q in poly]
        return out[::-1] if self.p.produce_side == "right" else out

    # --- spec --------------------------------------------------------------------------------

    def _aisle_lines(self) -> list[float]:
        """Across-axis centre of every gondola (n + 1 of them)."""
        base = self.gx0 if self.vertical else FRONT_Y
        return [base + self.pitch * g + DEPTH / 2 for g in range(self.p.aisles + 1)]

    def _zone_polys(self) -> dict[int, list[Pt]]:
        p, W, H = self.p, self.width, self.height
        lines = self._aisle_lines()
        polys: dict[int, list[Pt]] = {}
        front_top = FRONT_Y if self.vertical else lines[0]
        open_right = lines[0] if self.vertical else self.gx0
        back = (
            [
                (open_right, H),
                (self.notch_x, H),
                (self.notch_x, H - self.notch_h),
                (0.0, H - self.notch_h),
            ]
            if p.notch
            else [(open_right, H), (0.0, H)]
        )
        polys[0] = [
            (0.0, 0.0),
            (self.marginal_x0, 0.0),
            (self.marginal_x0, front_top),
            (open_right, front_top),
            *back,
        ]
        polys[self.marginal_zone] = _rect(self.marginal_x0, 0.0, W, front_top)
        # along-axis extent of each block's zones: a cross aisle belongs to the block before it
        if self.vertical:
            al = [FRONT_Y] + [b[0] for b in self.block_ext[1:]] + [H]
        else:
            al = [self.gx0] + [b[0] for b in self.block_ext[1:]] + [W]
        for k in range(p.blocks):
            for c in range(p.aisles):
                a0, a1 = al[k], al[k + 1]
                b0 = lines[c]
                b1 = lines[c + 1] if c < p.aisles - 1 else (W if self.vertical else H)
                polys[self.zone_for_aisle(k, c)] = (
                    _rect(b0, a0, b1, a1) if self.vertical else _rect(a0, b0, a1, b1)
                )
        return polys

    def _obstacles(self) -> list[tuple[str, list[Pt], float, str | None]]:
        p, W, H, t = self.p, self.width, self.height, WALL
        n = p.aisles
        obs: list[tuple[str, list[Pt], float, str | None]] = []
        for poly in (
            _rect(0, 0, W, t),
            _rect(0, H - t, W, H),
            _rect(0, t, t, H - t),
            _rect(W - t, t, W, H - t),
        ):
            obs.append(("wall", poly, 3.2, None))
        if p.notch:
            obs.append(("wall", _rect(0, H - self.notch_h, self.notch_x, H), 3.2, None))

        def dept(k: int, c: int) -> str:
            return self.depts[n * k + c]

        half = DEPTH / 2
        for k, (a0, a1) in enumerate(self.block_ext):
            for g in range(n + 1):
                b = (self.gx0 if self.vertical else FRONT_Y) + self.pitch * g
                lo = dept(k, g - 1) if g > 0 else ("produce" if self.vertical else "seasonal")
                hi = dept(k, min(g, n - 1))
                for (b0, b1), d in (((b, b + half), lo), ((b + half, b + DEPTH), hi)):
                    poly = _rect(b0, a0, b1, a1) if self.vertical else _rect(a0, b0, a1, b1)
                    obs.append(("shelf", poly, 1.8, d))
        lines = self._aisle_lines()
        ws = WALL_SHELF
        if self.vertical:
            # right wall: per block; back wall: per column of the last block
            al = [FRONT_Y] + [b[0] for b in self.block_ext[1:]] + [H - t - ws]
            for k in range(p.blocks):
                obs.append(
                    ("shelf", _rect(W - t - ws, al[k], W - t, al[k + 1]), 2.0, dept(k, n - 1))
                )
            for c in range(n):
                x0 = self.gx0 if c == 0 else lines[c]
                x1 = W - t if c == n - 1 else lines[c + 1]
                obs.append(("shelf", _rect(x0, H - t - ws, x1, H - t), 2.0, dept(p.blocks - 1, c)))
        else:
            # back wall: per block; right wall: per row of the last block
            al = [self.gx0] + [b[0] for b in self.block_ext[1:]] + [W - t - ws]
            for k in range(p.blocks):
                obs.append(
                    ("shelf", _rect(al[k], H - t - ws, al[k + 1], H - t), 2.0, dept(k, n - 1))
                )
            for c in range(n):
                y0 = lines[0] if c == 0 else lines[c]
                y1 = H - t - ws if c == n - 1 else lines[c + 1]
                obs.append(("shelf", _rect(W - t - ws, y0, W - t, y1), 2.0, dept(p.blocks - 1, c)))
        # the open produce area: wall coolers, a back shelf, produce tables
        top = self.open_top
        obs.append(("shelf", _rect(t, FRONT_Y, t + 0.6, top - ws), 1.6, "produce"))
        obs.append(
            (
                "shelf",
                _rect(
                    t + 0.6,
                    top - ws,
                    min(p.open_width_m - 0.5, self.notch_x if p.notch else 1e9),
                    top,
                ),
                2.0,
                "produce",
            )
        )
        for cx in self.table_x:
            for cy in self.table_y:
                obs.append(("shelf", _rect(cx - 0.7, cy - 0.6, cx + 0.7, cy + 0.6), 0.9, "produce"))
        for x in self.checkout_x:
            obs.append(
                ("checkout", _rect(x, CHECKOUT_Y[0], x + CHECKOUT_W, CHECKOUT_Y[1]), 0.95, None)
            )
        for x in self.marginal_shelves:
            obs.append(("shelf", _rect(x, t, x + 0.6, 2.8), 1.5, "seasonal"))
        return obs

    def spec(self, slug: str, name: str) -> StoreSpec:
        polys = self._zone_polys()
        n_aisle = self.p.blocks * self.p.aisles
        zones = [
            Zone(
                id=0,
                name="Open area: fresh produce, entrance, checkouts",
                department="produce",
                color=OPEN_COLOR,
                polygon=self._poly(polys[0]),
            )
        ]
        for i in range(n_aisle):
            zones.append(
                Zone(
                    id=i + 1,
                    name=f"Aisle {i + 1}",
                    department=self.depts[i],
                    color=PALETTE[i],
                    polygon=self._poly(polys[i + 1]),
                )
            )
        zones.append(
            Zone(
                id=self.marginal_zone,
                name="Marginal area: short corridors",
                department="seasonal",
                color=MARGINAL_COLOR,
                polygon=self._poly(polys[self.marginal_zone]),
            )
        )
        obstacles = [
            Obstacle(kind=k, polygon=self._poly(poly), height_m=h, department=d)
            for k, poly, h, d in self._obstacles()
        ]
        return StoreSpec(
            slug=slug,
            name=name,
            width_m=self.width,
            height_m=self.height,
            obstacles=obstacles,
            zones=zones,
            entrance=self._pt(ENTRANCE),
            exit=self._pt(EXIT),
            checkouts=[self._pt((x, 2.2)) for x in self.lanes],
            camera_height_m=1.0,
        )

    def description(self) -> dict[str, object]:
        return {
            "name": self.p.name,
            "family": "parametric",
            "params": asdict(self.p),
            "width_m": self.width,
            "height_m": self.height,
            "zones": 2 + self.p.blocks * self.p.aisles,
            "departments": self.depts,
        }

    # --- routes ------------------------------------------------------------------------------

    def _connect(self, a: Pt, b: Pt) -> list[Pt]:
        """Via points from a to b along walkways (canonical frame): for vertical aisles across to
        the lane beside the first gondola, along it, and across again; for horizontal aisles
        down the current corridor to the front walkway, along it and up again."""
        if self.vertical:
            lane = self.gx0 - 0.5
            return [(lane, a[1]), (lane, b[1])]
        return [(a[0], 4.0), (b[0], 4.0)]

    def tour(
        self, parity: int, offset: float, scope: str = "full", held_out: bool = False
    ) -> list[list[Pt]]:
        """A store tour as legs of via points (see `worker.sim.routes.tour`).

        ``parity`` flips the direction of every pass, ``offset`` shifts the cart sideways (metres)
        in every aisle and walkway, ``held_out`` turns from one aisle into the next on other lines
        across the walkways (0.3 m beyond the training tours' turns) and takes another checkout.
        """
        p, W, H = self.p, self.width, self.height
        n = p.aisles
        full = scope == "full"
        legs: list[list[Pt]] = []
        # produce lanes, front to back and back again
        lanes = self.produce_lanes if full else self.produce_lanes[-2:]
        y_hi = self.open_top - WALL_SHELF - 1.0
        if not full:
            y_hi = min(y_hi, FRONT_Y + 7.0)
        produce: list[Pt] = []
        for i, x in enumerate(lanes):
            ys = (FRONT_Y, y_hi) if (i + parity) % 2 == 0 else (y_hi, FRONT_Y)
            produce += [(x + offset * 0.5, ys[0]), (x + offset * 0.5, ys[1])]
        legs.append(produce)
        # every aisle of every block plus the corridor beyond the last gondola, serpentine
        base = self.gx0 if self.vertical else FRONT_Y
        centres = [base + self.pitch * c + DEPTH + p.aisle_width_m / 2 for c in range(n)]
        centres.append(base + self.pitch * n + DEPTH + BACK / 2)
        shift = 0.3 if held_out else 0.0
        ends = []
        for k in range(p.blocks if full else 1):
            a0, a1 = self.block_ext[k]
            ends.append((a0 - (0.7 if self.vertical or k > 0 else 1.0) - shift, a1 + 0.7 + shift))
        cols = centres if full else centres[:3]
        seq = routes.serpentine(ends, [cols] * len(ends), parity, offset, self.vertical)
        # in and out without a transit through an aisle (it would retrace another run's pass):
        # along the lane beside the first gondola (vertical aisles) or the front walkway
        if self.vertical:
            lane = self.gx0 - 0.5
            legs.append([(lane, seq[0][1]), *seq, (lane, seq[-1][1]), (lane, 4.0)])
        else:
            legs.append([(seq[0][0], 4.0), *seq, (seq[-1][0], 4.0)])
        if full:
            sgn = 1 if parity % 2 == 0 else -1
            # the front walkway, then the cross aisle(s) and the far corridor, each reached along
            # walkways and the lane beside the first gondola (never through an aisle)
            outer = W - WALL - WALL_SHELF - 0.4  # 0.4 m beyond any pass of the far corridor
            xs = (self.gx0 - 0.8, outer)
            xs = xs if sgn > 0 else xs[::-1]
            walks = [[(xs[0], 4.0 + offset), (xs[1], 4.0 + offset)]]
            crosses = [b[1] + CROSS / 2 for b in self.block_ext[:-1]]
            crosses.append(self.block_ext[-1][1] + BACK / 2)
            if self.vertical:
                for j, y in enumerate(crosses):
                    x_a, x_b = (xs[1], xs[0]) if j % 2 == 0 else xs
                    walks.append([(x_a, y + offset), (x_b, y + offset)])
            else:
                ys = (FRONT_Y - 0.9, H - WALL - WALL_SHELF - 0.4)
                ys = ys if sgn > 0 else ys[::-1]
                for j, x in enumerate(crosses):
                    y_a, y_b = ys if j % 2 == 0 else ys[::-1]
                    walks.append([(x + offset, y_a), (x + offset, y_b)])
            cur = legs[-1][-1]
            for w in walks:
                legs.append([*self._connect(cur, w[0]), *w])
                cur = w[-1]
            corr = self.marginal_corridors if sgn > 0 else self.marginal_corridors[::-1]
            for i, x in enumerate(corr):
                dead_end = [(x + offset * 0.5, 3.6), (x + offset * 0.5, 1.1)]
                legs.append([*self._connect(cur, dead_end[0]), *dead_end] if i == 0 else dead_end)
                legs.append([(x + offset * 0.5, 3.6)])
        k = parity % len(self.lanes)
        if held_out:
            k = len(self.lanes) - 1 - k
        lane = self.lanes[k]
        legs.append([(lane, 3.7), (lane, 0.8)])
        legs.append([EXIT])
        return [[self._pt(q) for q in leg] for leg in legs]


def build_layout(
    params: LayoutParams, slug: str | None = None
) -> tuple[StoreSpec, dict[str, object]]:
    """StoreSpec and description (name, parameters) of a parametric layout."""
    lay = Layout(params)
    name = f"Demo supermarket, layout {params.name}"
    spec = lay.spec(slug or f"demo-{params.name}", name)
    return spec, lay.description()
