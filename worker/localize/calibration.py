"""Zone confidence that means what it says: isotonic calibration, ECE, the reliability diagram.

The smoother's zone confidence is the posterior mass in the zone, which is over-confident (the
HMM multiplies evidence over frames as if each were independent). Training fits a monotone map
from that raw confidence to the observed zone accuracy on the validation blocks (never on the
benchmark's held-out runs or sessions), by pool-adjacent-violators isotonic regression, and the
localizer applies it to every frame. `egocart bench calibration` measures the expected
calibration error on held-out runs and draws the reliability diagram.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

N_BINS = 10


def fit_isotonic(conf: np.ndarray, correct: np.ndarray, min_frames: int = 20) -> dict[str, Any]:
    """A monotone non-decreasing map conf -> accuracy as knots for np.interp.

    With fewer than min_frames frames there is nothing to fit: the identity map is returned
    (and says so), so a tiny store keeps its raw confidence rather than a noisy step."""
    x = np.asarray(conf, np.float64)
    y = np.asarray(correct, np.float64)
    ok = np.isfinite(x)
    x, y = x[ok], y[ok]
    if len(x) < min_frames:
        return {"method": "identity", "x": [0.0, 1.0], "y": [0.0, 1.0], "frames": len(x)}
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    # Pool adjacent violators on (value, weight) blocks.
    vals: list[float] = []
    wts: list[float] = []
    xs_lo: list[float] = []
    xs_hi: list[float] = []
    for xi, yi in zip(x, y, strict=True):
        vals.append(float(yi))
        wts.append(1.0)
        xs_lo.append(float(xi))
        xs_hi.append(float(xi))
        while len(vals) > 1 and vals[-2] > vals[-1]:
            w = wts[-2] + wts[-1]
            v = (vals[-2] * wts[-2] + vals[-1] * wts[-1]) / w
            lo = xs_lo[-2]
            hi = xs_hi[-1]
            for lst in (vals, wts, xs_lo, xs_hi):
                lst.pop()
            vals[-1], wts[-1], xs_lo[-1], xs_hi[-1] = v, w, lo, hi
    kx: list[float] = []
    ky: list[float] = []
    for v, lo, hi in zip(vals, xs_lo, xs_hi, strict=True):
        kx += [lo, hi]
        ky += [v, v]
    return {"method": "isotonic", "x": kx, "y": ky, "frames": len(x)}


def apply_calibration(cal: dict[str, Any] | None, conf: np.ndarray) -> np.ndarray:
    c = np.asarray(conf, np.float64)
    if not cal or cal.get("method") == "identity":
        return c
    return np.clip(np.interp(c, cal["x"], cal["y"]), 0.0, 1.0)


def reliability(
    conf: np.ndarray, correct: np.ndarray, n_bins: int = N_BINS
) -> tuple[float, list[dict[str, float]]]:
    """Expected calibration error (bins of equal width) and the per-bin figures."""
    c = np.asarray(conf, np.float64)
    y = np.asarray(correct, np.float64)
    n = len(c)
    bins: list[dict[str, float]] = []
    ece = 0.0
    edges = np.linspace(0, 1, n_bins + 1)
    which = np.clip(np.digitize(c, edges[1:-1], right=True), 0, n_bins - 1)
    for b in range(n_bins):
        m = which == b
        k = int(m.sum())
        if not k:
            continue
        acc, mc = float(y[m].mean()), float(c[m].mean())
        ece += k / n * abs(acc - mc)
        bins.append(
            {"lo": float(edges[b]), "hi": float(edges[b + 1]), "n": k, "conf": mc, "acc": acc}
        )
    return float(ece), bins


def reliability_png(
    path: Path,
    curves: dict[str, list[dict[str, float]]],
    title: str,
    size: int = 560,
) -> Path:
    """The reliability diagram as a PNG (PIL only): accuracy against confidence per bin, one
    curve per entry of `curves` (e.g. raw and calibrated), with the diagonal and bin counts."""
    from PIL import Image, ImageDraw, ImageFont

    w, h = size, size
    m_l, m_r, m_t, m_b = 64, 20, 44, 96
    img = Image.new("RGB", (w, h), "white")
    d = ImageDraw.Draw(img)
    font = ImageFont.load_default()
    x0, y0, x1, y1 = m_l, m_t, w - m_r, h - m_b

    def px(c: float, a: float) -> tuple[float, float]:
        return x0 + c * (x1 - x0), y1 - a * (y1 - y0)

    d.rectangle([x0, y0, x1, y1], outline="#888888")
    for t in np.linspace(0, 1, 6):
        xa, _ = px(float(t), 0)
        _, ya = px(0, float(t))
        d.line([xa, y1, xa, y1 + 4], fill="#444444")
        d.line([x0 - 4, ya, x0, ya], fill="#444444")
        d.text((xa - 8, y1 + 6), f"{t:.1f}", fill="#222222", font=font)
        d.text((x0 - 30, ya - 6), f"{t:.1f}", fill="#222222", font=font)
    d.line([px(0, 0), px(1, 1)], fill="#bbbbbb", width=1)
    d.text((x0, 12), title, fill="#111111", font=font)
    d.text(((x0 + x1) / 2 - 60, y1 + 22), "zone confidence (bin mean)", fill="#222222", font=font)
    d.text((6, y0 - 16), "zone accuracy", fill="#222222", font=font)
    colours = ["#d95f02", "#1b9e77", "#7570b3", "#e7298a"]
    ly = y1 + 42
    for i, (name, bins) in enumerate(curves.items()):
        col = colours[i % len(colours)]
        pts = [px(b["conf"], b["acc"]) for b in bins]
        if len(pts) > 1:
            d.line(pts, fill=col, width=2)
        total = sum(b["n"] for b in bins) or 1
        for b, (cx, cy) in zip(bins, pts, strict=True):
            r = 2 + 6 * (b["n"] / total) ** 0.5
            d.ellipse([cx - r, cy - r, cx + r, cy + r], outline=col, width=2)
        d.line([x0, ly + 6, x0 + 24, ly + 6], fill=col, width=3)
        d.text((x0 + 30, ly), name, fill="#111111", font=font)
        ly += 16
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path, format="PNG")
    return path
