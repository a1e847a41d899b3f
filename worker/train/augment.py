"""Photometric and small geometric augmentations that keep a frame's pose valid (no flips)."""

from __future__ import annotations

import cv2
import numpy as np


def augment(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Colour, lighting, blur, noise, a small crop and occluding blobs; BGR uint8 in and out."""
    h, w = img.shape[:2]
    # In place on one float32 image throughout: the same values as the plain expressions in the
    # comments, without a new 0.9 MB array per step (the training's frame loader runs this twice
    # per labelled frame beside the backbone).
    out = img.astype(np.float32)
    # Lighting: global gain and offset, per-channel tint, gamma, and a smooth gradient (lamps).
    out *= rng.uniform(0.55, 1.45)  # out = out * gain + offset
    out += rng.uniform(-30, 30)
    out *= rng.uniform(0.85, 1.15, size=3)[None, None, :]
    if rng.random() < 0.5:
        gx = np.linspace(-1, 1, w)[None, :, None] * rng.uniform(-0.35, 0.35)
        gy = np.linspace(-1, 1, h)[:, None, None] * rng.uniform(-0.35, 0.35)
        out *= 1.0 + gx + gy
    np.clip(out, 0, 255, out=out)
    out /= 255.0  # gamma (255 * (out / 255) ** g)
    np.power(out, np.float32(rng.uniform(0.7, 1.4)), out=out)
    out *= 255.0
    if rng.random() < 0.3:
        # Desaturate part-way: out = a * out + (1 - a) * mean over the channels
        grey = out[:, :, 0] + out[:, :, 1]
        grey += out[:, :, 2]
        grey /= np.float32(3.0)
        a = rng.uniform(0.3, 1.0)
        out *= a
        grey *= 1 - a
        out += grey[:, :, None]
    res: np.ndarray = np.clip(out, 0, 255, out=out).astype(np.uint8)
    # Small crop (<= 8% per side) resized back: the view shifts by well under the pose error.
    if rng.random() < 0.6:
        cx = int(rng.uniform(0, 0.08) * w)
        cy = int(rng.uniform(0, 0.08) * h)
        cw = w - cx - int(rng.uniform(0, 0.08) * w)
        ch = h - cy - int(rng.uniform(0, 0.08) * h)
        res = cv2.resize(res[cy : cy + ch, cx : cx + cw], (w, h), interpolation=cv2.INTER_LINEAR)
    if rng.random() < 0.5:
        # Occluders: shoppers and carts appear as large blobs in front of the shelves.
        for _ in range(int(rng.integers(1, 4))):
            bw, bh = int(rng.uniform(0.1, 0.35) * w), int(rng.uniform(0.2, 0.7) * h)
            x0, y0 = int(rng.uniform(0, w - bw)), int(rng.uniform(0, h - bh))
            colour = tuple(int(c) for c in rng.integers(0, 256, 3))
            cv2.rectangle(res, (x0, y0), (x0 + bw, y0 + bh), colour, -1)
    if rng.random() < 0.4:
        k = int(rng.choice([3, 5]))
        res = cv2.GaussianBlur(res, (k, k), 0)
    if rng.random() < 0.5:
        # in place on the float64 noise: the same values as clip(res + noise), fewer passes
        noise = rng.normal(0, rng.uniform(2, 10), res.shape)
        noise += res
        res = np.clip(noise, 0, 255, out=noise).astype(np.uint8)
    return res
