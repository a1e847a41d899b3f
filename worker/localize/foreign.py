"""Frames that are not of the store: for the out-of-store rows of the benchmark and for tests.

- another layout: the demo renderer on a different store plan (same textures and lighting, so
  only the layout differs: the hardest kind of foreign frame);
- test patterns: SMPTE-style colour bars (with a moving box, as broadcast test clips have),
  uniform noise, black frames;
- a covered lens: a hand or a cloth over the camera, dark and out of focus, for a stretch
  inside an otherwise normal session.

`other_layout_store()` names the second store: a layout of the demo-store generator's family
(`egocart demo-store generate --layout crosswise`), not the store's own; `plain_store()` is a
plainer plan outside that family (three 14 m shelves).
"""

from __future__ import annotations

import itertools

import numpy as np

from backend.domain.spec import StoreSpec

FOREIGN_KINDS = ("other_layout", "plain_store", "colour_bars", "noise", "black")


OTHER_LAYOUTS = ("crosswise", "lshape")  # the generator's second stores (worker.sim.layouts)


def other_layout_name(own_layout: str | None = None) -> str:
    """The generated layout used as "another store": crosswise, or lshape for a crosswise store."""
    return next(n for n in OTHER_LAYOUTS if n != own_layout)


def other_layout_store(own_layout: str | None = None) -> StoreSpec:
    """A second store plan from the demo-store generator's layout family (same shelf textures,
    signs and lighting as the demo store, so only the plan differs: the hardest foreign case)."""
    from worker.sim.layouts import build_layout, params_for

    name = other_layout_name(own_layout)
    spec, _ = build_layout(params_for(name), slug=f"other-{name}")
    return spec


def other_layout_frames(
    n: int,
    width: int,
    height: int,
    seed: int = 0,
    own_layout: str | None = None,
    layout: str | None = None,
    layout_seed: int = 0,
) -> list[np.ndarray]:
    """n RGB frames of a cart driving the other layout's mapping tour (every aisle, 1 m/s at
    3 fps), starting `seed` frames in so different seeds see different stretches. `layout`
    (with `layout_seed`, e.g. "random") names the layout instead of the bench's other one."""
    from worker.sim.layouts import build_layout, params_for
    from worker.sim.render import Renderer
    from worker.sim.routes import tours_for

    if layout is None:
        name, spec = other_layout_name(own_layout), other_layout_store(own_layout)
    else:
        name = layout
        spec, _ = build_layout(params_for(layout, layout_seed), slug=f"other-{layout}")
    r = Renderer(spec, width=width, height=height, seed=seed)
    pts: list[np.ndarray] = []
    for leg in tours_for(name, layout_seed)(0, 0.0, "full", False):
        way = np.asarray(leg, np.float64)
        for a, b in itertools.pairwise(way):
            k = max(1, int(np.linalg.norm(b - a) / (1.0 / 3.0)))
            pts += [a + (b - a) * i / k for i in range(k)]
    pts_a = np.array(pts)
    d = np.gradient(pts_a, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    start = (seed * 37) % max(1, len(pts_a) - n) if len(pts_a) > n else 0
    out = []
    for i in range(start, min(len(pts_a), start + n)):
        img, _ = r.render(float(pts_a[i, 0]), float(pts_a[i, 1]), float(d[i, 0]), float(d[i, 1]))
        out.append(img)
    while len(out) < n:  # a short plan: drive it again
        out.append(out[len(out) % max(1, len(out))])
    return out


def plain_store() -> StoreSpec:
    """A plain plan unlike the generator's family: 20 x 14 m, three long shelves, four zones."""
    shelves = [
        {
            "kind": "shelf",
            "department": dept,
            "height_m": 1.8,
            "polygon": [(3, y0), (17, y0), (17, y0 + 1), (3, y0 + 1)],
        }
        for y0, dept in ((3.0, "dry"), (7.0, "drinks"), (11.0, "household"))
    ]
    zones = [
        {
            "id": i,
            "name": f"Zone {i}",
            "department": dept,
            "color": color,
            "polygon": [(5 * i, 0), (5 * i + 5, 0), (5 * i + 5, 14), (5 * i, 14)],
        }
        for i, (dept, color) in enumerate(
            (
                ("dry", "#c08040"),
                ("drinks", "#4080c0"),
                ("household", "#80c040"),
                ("bakery", "#c0a060"),
            )
        )
    ]
    return StoreSpec.model_validate(
        {
            "slug": "other-layout",
            "name": "Another layout",
            "width_m": 20,
            "height_m": 14,
            "obstacles": shelves,
            "zones": zones,
        }
    )


def plain_store_frames(n: int, width: int, height: int, seed: int = 0) -> list[np.ndarray]:
    """n RGB frames of a cart driving the plain plan's aisles (a serpentine at 1 m/s, 3 fps)."""
    from worker.sim.render import Renderer

    spec = plain_store()
    r = Renderer(spec, width=width, height=height, seed=seed)
    way = np.array([(1.5, 1.5), (18.5, 1.5), (18.5, 5.5), (1.5, 5.5), (1.5, 9.5), (18.5, 9.5)])
    pts: list[np.ndarray] = []
    for a, b in itertools.pairwise(way):
        k = max(1, int(np.linalg.norm(b - a) / (1.0 / 3.0)))
        pts += [a + (b - a) * i / k for i in range(k)]
    pts_a = np.array(pts)
    d = np.gradient(pts_a, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    step = max(1, len(pts_a) // max(n, 1))
    out = []
    for i in range(0, len(pts_a), step)[:n]:
        img, _ = r.render(float(pts_a[i, 0]), float(pts_a[i, 1]), float(d[i, 0]), float(d[i, 1]))
        out.append(img)
    while len(out) < n:  # a short plan: drive it again
        out.append(out[len(out) % max(1, len(out))])
    return out


def colour_bars(n: int, width: int, height: int) -> list[np.ndarray]:
    """SMPTE-style bars with a white box moving across the lower band (RGB uint8)."""
    bars = np.array(
        [
            (192, 192, 192),
            (192, 192, 0),
            (0, 192, 192),
            (0, 192, 0),
            (192, 0, 192),
            (192, 0, 0),
            (0, 0, 192),
        ],
        np.uint8,
    )
    base = np.zeros((height, width, 3), np.uint8)
    cols = (np.arange(width) * len(bars)) // width
    base[: int(height * 0.67)] = bars[cols][None]
    base[int(height * 0.67) : int(height * 0.75)] = bars[::-1][cols][None]
    lower = np.linspace(0, 255, width).astype(np.uint8)
    base[int(height * 0.75) :] = lower[None, :, None]
    out = []
    for i in range(n):
        img = base.copy()
        x = (i * 7) % max(1, width - 16)
        img[int(height * 0.8) : int(height * 0.8) + 12, x : x + 16] = 255
        out.append(img)
    return out


def noise(n: int, width: int, height: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (height, width, 3), dtype=np.uint8) for _ in range(n)]


def black(n: int, width: int, height: int, seed: int = 0) -> list[np.ndarray]:
    """Black frames with a little sensor noise, as a camera in the dark records them."""
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 6, (height, width, 3), dtype=np.uint8) for _ in range(n)]


def covered_lens(frames: list[np.ndarray], seed: int = 0) -> list[np.ndarray]:
    """The same frames as seen through a hand over the lens: dark, warm, out of focus."""
    import cv2

    rng = np.random.default_rng(seed)
    out = []
    for f in frames:
        blur = cv2.GaussianBlur(f, (0, 0), sigmaX=max(f.shape[:2]) / 6)
        tint = np.array([70, 40, 30], np.float32)  # skin seen from behind, lit through
        img = 0.15 * blur.astype(np.float32) + tint + rng.normal(0, 2, f.shape)
        out.append(np.clip(img, 0, 255).astype(np.uint8))
    return out


def foreign_frames(
    kind: str, n: int, width: int, height: int, seed: int = 0, own_layout: str | None = None
) -> list[np.ndarray]:
    if kind == "other_layout":
        return other_layout_frames(n, width, height, seed, own_layout)
    if kind == "plain_store":
        return plain_store_frames(n, width, height, seed)
    if kind == "colour_bars":
        return colour_bars(n, width, height)
    if kind == "noise":
        return noise(n, width, height, seed)
    if kind == "black":
        return black(n, width, height, seed)
    raise ValueError(f"unknown kind of foreign frame {kind!r}; one of {', '.join(FOREIGN_KINDS)}")
