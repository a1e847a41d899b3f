"""Procedural textures: product facings by department, end caps, walls, signs, floor, ceiling.

Everything is drawn with numpy from a seeded generator keyed by names (crc32, never Python's
salted ``hash``), so the same store and seed give the same texels on every machine.
Shelf faces are assembled from a small library of 1 m modules per department, and departments of
one family share some modules: the repeated structures that make EgoCart hard.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import cv2
import numpy as np

TPPM = 50  # texels per metre along a face
TROWS = 96  # texels over a face's full height
MODULE_M = 1.0

FAMILY_HUES: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    # hue range (deg), saturation range, value range
    "fresh": ((15, 50), (0.35, 0.85), (0.45, 0.95)),
    "chilled": ((190, 230), (0.05, 0.6), (0.75, 1.0)),
    "drinks": ((90, 360), (0.4, 0.95), (0.25, 0.8)),
    "dry": ((0, 60), (0.55, 1.0), (0.6, 1.0)),
    "nonfood": ((180, 330), (0.1, 0.7), (0.6, 1.0)),
}


def rng_for(*keys: object) -> np.random.Generator:
    """A generator seeded from names and numbers, stable across processes and platforms."""
    return np.random.default_rng([zlib.crc32(repr(k).encode()) for k in keys])


def _hsv(rng: np.random.Generator, family: str, n: int) -> np.ndarray:
    (h0, h1), (s0, s1), (v0, v1) = FAMILY_HUES.get(family, FAMILY_HUES["dry"])
    h = rng.uniform(h0, h1, n) % 360
    s = rng.uniform(s0, s1, n)
    v = rng.uniform(v0, v1, n)
    c = v * s
    x = c * (1 - np.abs((h / 60) % 2 - 1))
    m = v - c
    k = (h // 60).astype(int)
    r = np.choose(k, [c, x, 0 * c, 0 * c, x, c])
    g = np.choose(k, [x, c, c, x, 0 * c, 0 * c])
    b = np.choose(k, [0 * c, 0 * c, x, c, c, x])
    return (np.stack([r + m, g + m, b + m], axis=1) * 255).astype(np.float32)


@dataclass(frozen=True)
class Product:
    width_m: float
    height_frac: float
    body: tuple[float, float, float]
    label: tuple[float, float, float]
    label_pos: float


@dataclass(frozen=True)
class Slot:
    """One group of identical facings on one shelf level of a module."""

    level: int
    x0_m: float
    count: int
    product: Product


def product_catalog(key: str, family: str, n: int, seed: int) -> list[Product]:
    """A department's (or family's) products: size and colours."""
    rng = rng_for("catalog", key, seed)
    body = _hsv(rng, family, n)
    label = _hsv(rng, family, n)
    light = rng.random(n) < 0.5
    label[light] = 0.35 * label[light] + 0.65 * 245.0
    out = []
    for i in range(n):
        out.append(
            Product(
                width_m=float(rng.choice([0.06, 0.08, 0.1, 0.12, 0.16, 0.22])),
                height_frac=float(rng.uniform(0.5, 0.92)),
                body=(float(body[i, 0]), float(body[i, 1]), float(body[i, 2])),
                label=(float(label[i, 0]), float(label[i, 1]), float(label[i, 2])),
                label_pos=float(rng.uniform(0.25, 0.6)),
            )
        )
    return out


def levels_for(height_m: float) -> list[tuple[float, float]]:
    """(bottom, top) metres of each shelf level above the kick plate."""
    n = 4 if height_m < 1.7 else 5 if height_m < 1.9 else 6
    edges = np.linspace(0.14, height_m - 0.06, n + 1)
    return [(float(edges[i]), float(edges[i + 1])) for i in range(n)]


def module_slots(products: list[Product], n_levels: int, rng: np.random.Generator) -> list[Slot]:
    """Fill each level of a 1 m module with groups of 1-6 facings of one product."""
    slots = []
    for lev in range(n_levels):
        x = 0.02
        while x < MODULE_M - 0.05:
            p = products[int(rng.integers(len(products)))]
            count = int(rng.integers(1, 7))
            count = max(1, min(count, int((MODULE_M - 0.02 - x) / p.width_m)))
            if x + p.width_m > MODULE_M - 0.02:
                break
            slots.append(Slot(lev, x, count, p))
            x += count * p.width_m + 0.01
    return slots


def _m2c(m: float) -> int:
    return round(m * TPPM)


def _z2r(z: float, height_m: float) -> int:
    return round((height_m - z) / height_m * TROWS)


def draw_shelf_face(
    length_m: float,
    height_m: float,
    placements: list[list[Slot]],
    header: tuple[float, float, float],
) -> np.ndarray:
    """A gondola side: back panel, kick plate, products per slot, price strips, uprights, header."""
    ncol = max(1, int(np.ceil(length_m * TPPM)))
    img = np.empty((TROWS, ncol, 3), np.float32)
    img[:] = (78, 80, 86)
    levels = levels_for(height_m)
    img[_z2r(0.14, height_m) :, :] = (48, 48, 52)
    for mi, slots in enumerate(placements):
        base = mi * MODULE_M
        for sl in slots:
            lo, hi = levels[sl.level]
            p = sl.product
            r_top = _z2r(lo + (hi - lo - 0.03) * p.height_frac + 0.03, height_m)
            r_bot = _z2r(lo + 0.03, height_m)
            r_lab = _z2r(lo + 0.03 + (hi - lo) * p.height_frac * p.label_pos, height_m)
            for k in range(sl.count):
                c0 = _m2c(base + sl.x0_m + k * p.width_m)
                c1 = min(ncol, _m2c(base + sl.x0_m + (k + 1) * p.width_m))
                if c0 >= ncol:
                    break
                img[r_top:r_bot, c0:c1] = p.body
                img[max(r_top, r_lab - 3) : min(r_bot, r_lab + 3), c0:c1] = p.label
                img[r_top : r_top + 1, c0:c1] *= 0.7
                if c1 - c0 > 2:
                    img[r_top:r_bot, c1 - 1 : c1] *= 0.6
            # price tag under the group
            c0 = _m2c(base + sl.x0_m)
            rr = _z2r(lo + 0.03, height_m)
            img[rr : rr + 2, c0 : min(ncol, c0 + 4)] = (40, 40, 40)
    for lo, _hi in levels:
        r = _z2r(lo + 0.03, height_m)
        img[r : r + 2, :] = (238, 236, 200)
    for mi in range(len(placements) + 1):
        c = _m2c(mi * MODULE_M)
        img[:, max(0, c - 1) : min(ncol, c + 1)] = (150, 152, 158)
    img[: max(1, _z2r(height_m - 0.05, height_m)), :] = header
    return img


def draw_endcap(
    length_m: float, height_m: float, dept_rgb: tuple[float, float, float], rng: np.random.Generator
) -> np.ndarray:
    """An end cap: stacked promotion boxes under a department-coloured banner."""
    ncol = max(1, int(np.ceil(length_m * TPPM)))
    img = np.empty((TROWS, ncol, 3), np.float32)
    img[:] = (70, 72, 76)
    banner = _z2r(height_m - 0.25, height_m)
    img[:banner] = dept_rgb
    img[banner // 3 : banner // 3 + 2, 2 : max(3, ncol - 2)] = (250, 250, 250)
    box = np.asarray(dept_rgb) * rng.uniform(0.5, 1.0) + rng.uniform(0, 90, 3)
    z = 0.12
    while z < height_m - 0.35:
        h = float(rng.uniform(0.18, 0.3))
        r0, r1 = _z2r(min(z + h, height_m - 0.3), height_m), _z2r(z, height_m)
        img[r0:r1, 1 : max(2, ncol - 1)] = np.clip(box * rng.uniform(0.8, 1.15), 0, 255)
        img[r0 : r0 + 1, :] *= 0.6
        z += h
    img[_z2r(0.12, height_m) :] = (48, 48, 52)
    return img


def draw_produce(length_m: float, height_m: float, rng: np.random.Generator) -> np.ndarray:
    """A produce table side: wooden crate with a colourful pile of fruit at the top."""
    ncol = max(1, int(np.ceil(length_m * TPPM)))
    img = np.empty((TROWS, ncol, 3), np.float32)
    img[:] = (128, 92, 58)
    for r in range(0, TROWS, 12):
        img[r : r + 1] = (96, 66, 40)
    top = _z2r(height_m - 0.22, height_m)
    fruit = np.array(
        [[200, 30, 30], [240, 160, 20], [240, 220, 60], [90, 170, 40], [120, 40, 120]], np.float32
    )
    c = 0
    while c < ncol:
        w = int(rng.integers(20, 45))
        col = fruit[int(rng.integers(len(fruit)))]
        blob = np.abs(np.sin(np.arange(w) * 0.9))[None, :, None] * 40.0
        img[:top, c : c + w] = col[None, None, :] - blob[:, : min(w, ncol - c)]
        c += w
    return img


def draw_wall(
    length_m: float, height_m: float, rng: np.random.Generator, doors: list[float]
) -> np.ndarray:
    """Painted wall with a darker dado, posters, and glass doors centred at ``doors`` (metres along)."""
    ncol = max(1, int(np.ceil(length_m * TPPM)))
    img = np.empty((TROWS, ncol, 3), np.float32)
    img[:] = (222, 220, 212)
    img[_z2r(1.0, height_m) :] = (176, 170, 160)
    s = float(rng.uniform(0.5, 3.0))
    while s < length_m - 1.5:
        w = float(rng.uniform(0.8, 1.6))
        col = rng.uniform(40, 230, 3)
        img[_z2r(2.7, height_m) : _z2r(1.8, height_m), _m2c(s) : _m2c(s + w)] = col
        img[_z2r(2.45, height_m) : _z2r(2.3, height_m), _m2c(s + 0.1) : _m2c(s + w - 0.1)] = (
            250 - col * 0.3
        )
        s += w + float(rng.uniform(2.0, 5.0))
    for d in doors:
        c0, c1 = _m2c(max(0.0, d - 0.8)), _m2c(min(length_m, d + 0.8))
        img[_z2r(2.3, height_m) :, c0:c1] = (176, 204, 214)
        img[_z2r(2.3, height_m) :, (c0 + c1) // 2 - 1 : (c0 + c1) // 2 + 1] = (90, 90, 96)
        img[_z2r(2.3, height_m) : _z2r(2.25, height_m), c0:c1] = (90, 90, 96)
    return img


def draw_checkout(length_m: float, height_m: float) -> np.ndarray:
    """Checkout counter: dark body, light worktop, black conveyor belt edge."""
    ncol = max(1, int(np.ceil(length_m * TPPM)))
    img = np.empty((TROWS, ncol, 3), np.float32)
    img[:] = (64, 66, 78)
    img[: _z2r(height_m - 0.08, height_m)] = (200, 200, 196)
    img[_z2r(height_m - 0.08, height_m) : _z2r(height_m - 0.14, height_m)] = (20, 20, 22)
    return img


def draw_sign(length_m: float, text: str, rgb: tuple[float, float, float]) -> np.ndarray:
    """A hanging department sign with its name written on it."""
    ncol = max(1, int(np.ceil(length_m * TPPM)))
    img = np.empty((TROWS, ncol, 3), np.uint8)
    img[:] = np.clip(np.asarray(rgb), 0, 255).astype(np.uint8)
    img[:6] = 245
    img[-6:] = 245
    scale = 1.6
    (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_DUPLEX, scale, 3)
    canvas = np.zeros((th + 20, max(tw + 10, 1), 3), np.uint8)
    canvas[:] = img[10, 0]
    cv2.putText(
        canvas, text, (5, th + 8), cv2.FONT_HERSHEY_DUPLEX, scale, (255, 255, 255), 3, cv2.LINE_AA
    )
    fit = cv2.resize(canvas, (ncol - 8, TROWS - 24), interpolation=cv2.INTER_AREA)
    img[12 : TROWS - 12, 4 : ncol - 4] = fit
    return img.astype(np.float32)


def draw_figure(
    length_m: float, parts: list[tuple[float, float, tuple[int, int, int]]], height_m: float
) -> np.ndarray:
    """An occluder side: horizontal bands (z0, z1, colour) over the face's height."""
    ncol = max(1, int(np.ceil(length_m * TPPM)))
    img = np.zeros((TROWS, ncol, 3), np.float32)
    for z0, z1, col in parts:
        img[_z2r(z1, height_m) : _z2r(z0, height_m)] = col
    return img


def mesh(img: np.ndarray) -> np.ndarray:
    """Wire-basket look for carts: a dark grid over a metallic body."""
    img[::6] *= 0.45
    img[:, ::5] *= 0.45
    return img


def floor_texture(
    width_m: float, height_m: float, ppm: int, warm: np.ndarray, seed: int
) -> np.ndarray:
    """Floor tiles (0.6 m) with per-tile shade and grout; ``warm`` marks the produce hall (bool grid)."""
    rng = rng_for("floor", seed)
    h, w = round(height_m * ppm), round(width_m * ppm)
    tile = round(0.6 * ppm)
    nty, ntx = h // tile + 1, w // tile + 1
    shade = rng.normal(0, 5, (nty, ntx)).astype(np.float32)
    rows = np.arange(h)
    cols = np.arange(w)
    ty, tx = rows // tile, cols // tile
    img = np.empty((h, w, 3), np.float32)
    img[:] = (196, 194, 186)
    img[warm] = (178, 150, 116)
    img += shade[ty][:, tx][..., None]
    img[(rows % tile) == 0] = (150, 148, 140)
    img[:, (cols % tile) == 0] = (150, 148, 140)
    return img


def ceiling_texture(width_m: float, height_m: float, ppm: int) -> np.ndarray:
    """Acoustic tiles with rows of bright light panels."""
    h, w = round(height_m * ppm), round(width_m * ppm)
    img = np.empty((h, w, 3), np.float32)
    img[:] = (206, 206, 202)
    tile = round(0.6 * ppm)
    img[(np.arange(h) % tile) == 0] = (160, 160, 160)
    img[:, (np.arange(w) % tile) == 0] = (160, 160, 160)
    ys = np.arange(h) / ppm
    xs = np.arange(w) / ppm
    in_y = ((ys % 2.4) > 0.9) & ((ys % 2.4) < 2.1)
    in_x = ((xs % 2.7) > 1.9) & ((xs % 2.7) < 2.3)
    img[np.ix_(in_y, in_x)] = (255, 255, 250)
    return img


def blur_levels(img: np.ndarray, sigmas: tuple[float, ...]) -> list[np.ndarray]:
    """The image and pre-filtered copies (a cheap same-size mip chain against aliasing)."""
    out = [img]
    for s in sigmas:
        out.append(cv2.GaussianBlur(img, (0, 0), s, borderType=cv2.BORDER_REPLICATE))
    return out
