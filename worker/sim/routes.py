"""Mapping and test routes through the demo store: every aisle, both directions, over the runs."""

from __future__ import annotations

from collections.abc import Callable

from worker.sim import store as st
from worker.sim.paths import Pt

TourFn = Callable[[int, float, str, bool], list[list[Pt]]]

PRODUCE_LANES = (1.45, 4.05, 6.65, 9.85)  # x of the lanes between produce tables and coolers
MARGINAL_X = (23.5, 25.9, 28.3, 30.7, 32.9)  # short dead-end corridors of the marginal area
RIGHT_X = 32.0  # perimeter corridor right of the last gondola
LOWER_Y = (4.5, 12.9)
UPPER_Y = (13.9, 21.5)


def tour(parity: int, offset: float, scope: str = "full", reverse: bool = False) -> list[list[Pt]]:
    """A store tour as legs of via points; a stop (and turn in place) separates the legs.

    ``parity`` flips the direction of every aisle pass, ``offset`` shifts the cart sideways in the
    aisles (metres), ``scope`` "full" covers the whole store, "small" a corner of it (tiny preset),
    ``reverse`` drives each block's aisles in the opposite column order (the turns from one aisle
    into the next then cross the walkways the other way: other crossings than the forward tours).
    """
    legs: list[list[Pt]] = []
    produce: list[Pt] = []
    lanes = PRODUCE_LANES if scope == "full" else PRODUCE_LANES[2:]
    for i, x in enumerate(lanes):
        ys = (5.0, 21.2) if (i + parity) % 2 == 0 else (21.2, 5.0)
        if scope != "full":
            ys = (5.0, 12.0) if (i + parity) % 2 == 0 else (12.0, 5.0)
        produce += [(x + offset * 0.5, ys[0]), (x + offset * 0.5, ys[1])]
    legs.append(produce)
    n_cols = 7 if scope == "full" else 3
    for block, (y0, y1) in enumerate((LOWER_Y, UPPER_Y)):
        if scope != "full" and block == 1:
            break
        lines = [st.aisle_centre_x(col) for col in range(n_cols)]
        if scope == "full":
            lines.append(RIGHT_X)
        cols = list(range(len(lines)))
        aisles: list[Pt] = []
        for col in cols[::-1] if reverse else cols:
            x = lines[col] + offset
            up = (col + parity + block) % 2 == 0
            aisles += [(x, y0), (x, y1)] if up else [(x, y1), (x, y0)]
        legs.append(aisles)
    if scope == "full":
        # back corridor, cross aisle and front corridor, each in the direction the parity gives
        # (offset too: held-out runs drive a little off the mapping lines)
        xs = (11.2, 32.5) if parity % 2 == 0 else (32.5, 11.2)
        # (the back corridor is only 1.4 m wide: half the offset there)
        legs.append([(xs[0], 21.5 + offset * 0.5), (xs[1], 21.5 + offset * 0.5)])
        legs.append([(xs[1], 13.4 + offset), (xs[0], 13.4 + offset)])
        legs.append([(xs[0], 4.2 + offset * 0.75), (xs[1], 4.2 + offset * 0.75)])
        for x in MARGINAL_X if parity % 2 == 0 else MARGINAL_X[::-1]:
            legs.append([(x, 3.6), (x, 1.1)])  # into the dead end, then turn around
            legs.append([(x, 3.6)])
    k = parity % len(st.CHECKOUT_X)
    lane = st.checkout_lanes()[len(st.CHECKOUT_X) - 1 - k if reverse else k]
    legs.append([(lane, 3.7), (lane, 0.8)])
    legs.append([st.EXIT])
    return legs


def tours_for(layout: str = "egocart", seed: int = 0) -> TourFn:
    """The tour function of a layout: this module's hand-made one for egocart, else routes made
    from the parametric layout's description (`worker.sim.layouts.Layout.tour`)."""
    if layout == "egocart":
        return tour
    from worker.sim import layouts

    return layouts.Layout(layouts.params_for(layout, seed)).tour
