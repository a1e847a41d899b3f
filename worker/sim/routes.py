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
LANE_X = 10.5  # lane between the produce area and the first gondola
OUTER_X = 32.8  # outer line of the perimeter corridor: 0.4 m beyond any tour's pass there
HELD_OUT_LOWER_Y = (4.0, 13.3)  # held-out tours turn between aisles on other lines
HELD_OUT_UPPER_Y = (13.5, 21.7)


def tour(parity: int, offset: float, scope: str = "full", held_out: bool = False) -> list[list[Pt]]:
    """A store tour as legs of via points; a stop (and turn in place) separates the legs.

    ``parity`` flips the direction of every aisle pass, ``offset`` shifts the cart sideways in the
    aisles (metres), ``scope`` "full" covers the whole store, "small" a corner of it (tiny preset),
    ``held_out`` turns from one aisle into the next on other lines across the walkways (0.4-0.5 m
    from the training tours' turns: other crossings) and leaves by another checkout lane.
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
    lines = [st.aisle_centre_x(col) for col in range(n_cols)]
    if scope == "full":
        lines.append(RIGHT_X)
    ends = [HELD_OUT_LOWER_Y, HELD_OUT_UPPER_Y] if held_out else [LOWER_Y, UPPER_Y]
    if scope != "full":
        ends = ends[:1]
    seq = serpentine(ends, [lines] * len(ends), parity, offset)
    # in and out along the lane between the produce area and the first gondola, never through
    # an aisle: a transit down an aisle would retrace some other run's pass
    out: list[Pt] = [(LANE_X, seq[-1][1])] + ([(LANE_X, 21.5)] if scope == "full" else [])
    legs.append([(LANE_X, seq[0][1]), *seq, *out])
    if scope == "full":
        # back corridor, cross aisle and front corridor, each in the direction the parity gives
        # (offset too: held-out runs drive a little off the mapping lines)
        xs = (11.2, OUTER_X) if parity % 2 == 0 else (OUTER_X, 11.2)
        # (the back corridor is only 1.4 m wide: half the offset there)
        legs.append([(xs[0], 21.5 + offset * 0.5), (xs[1], 21.5 + offset * 0.5)])
        legs.append([(xs[1], 13.4 + offset), (xs[0], 13.4 + offset)])
        legs.append([(xs[0], 4.2 + offset * 0.75), (xs[1], 4.2 + offset * 0.75)])
        for x in MARGINAL_X if parity % 2 == 0 else MARGINAL_X[::-1]:
            legs.append([(x, 3.6), (x, 1.1)])  # into the dead end, then turn around
            legs.append([(x, 3.6)])
    k = parity % len(st.CHECKOUT_X)
    lane = st.checkout_lanes()[len(st.CHECKOUT_X) - 1 - k if held_out else k]
    legs.append([(lane, 3.7), (lane, 0.8)])
    legs.append([st.EXIT])
    return legs


def serpentine(
    ends: list[tuple[float, float]],
    lines: list[list[float]],
    parity: int,
    offset: float,
    vertical: bool = True,
) -> list[Pt]:
    """Every pass of every block in one drive without transits through an aisle.

    ``ends[k]`` are block k's turn lines (along the aisle axis), ``lines[k]`` the across-axis
    centre of each of its passes. Parity 0: the first block ends in the cross aisle, the second
    starts there at the column where the first ended and goes back in the other column order.
    Parity 1 drives the same via points backwards, so every pass is in the other direction.
    """
    seq: list[Pt] = []
    for k, ((a0, a1), ls) in enumerate(zip(ends, lines, strict=True)):
        cols = list(range(len(ls)))
        if k % 2 == 1:
            cols = cols[::-1]
        up = len(cols) % 2 == 1 if k == 0 and len(ends) > 1 else True
        for c in cols:
            b = ls[c] + offset
            for a in (a0, a1) if up else (a1, a0):
                seq.append((b, a) if vertical else (a, b))
            up = not up
    return seq[::-1] if parity % 2 else seq


def tours_for(layout: str = "egocart", seed: int = 0) -> TourFn:
    """The tour function of a layout: this module's hand-made one for egocart, else routes made
    from the parametric layout's description (`worker.sim.layouts.Layout.tour`)."""
    if layout == "egocart":
        return tour
    from worker.sim import layouts

    return layouts.Layout(layouts.params_for(layout, seed)).tour
