"""How often the admin stand-in's click noise alone pushes a right piece's points residual over a
threshold (the check behind ``POINTS_MAX_RESIDUAL_M``).

    python -m worker.sweeps.click_noise [--noise 0.2] [--trials 2000]

A right path (a gently curving aisle stretch of 2, 5 or 15 m, 20 keyframes) gets 2 or 3 clicks at
keyframes far apart, the true position plus Gaussian noise per axis (the stand-in's 0.2 m), and is
fitted as the store page fits it (``fit_points``). Printed: the residual's median, 95th and 99th
percentiles and the share over 0.3, 0.4 and 0.5 m.
"""

from __future__ import annotations

import click
import numpy as np

from backend.domain.placement import Piece, fit_points


@click.command()
@click.option("--noise", default=0.2, show_default=True, help="Click error per axis (m).")
@click.option("--trials", default=2000, show_default=True)
@click.option("--seed", default=0, show_default=True)
def main(noise: float, trials: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    print("path m  clicks | median  p95   p99  | > 0.3 m  > 0.4 m  > 0.5 m")
    for length in (2.0, 5.0, 15.0):
        xs = np.linspace(0.0, length, 20)
        xy = np.c_[xs, 0.3 * np.sin(xs)]
        piece = Piece("run", np.arange(20), xy, np.tile([1.0, 0.0], (20, 1)), 1.0)
        for n in (2, 3):
            idx = np.linspace(0, 19, n).astype(int)
            res = np.empty(trials)
            for k in range(trials):
                at = xy[idx] + rng.normal(0.0, noise, (n, 2))
                pairs = [(int(i), float(x), float(y)) for i, (x, y) in zip(idx, at, strict=True)]
                res[k] = fit_points(piece, pairs).residual_m
            q = np.percentile(res, [50, 95, 99])
            over = [(res > t).mean() for t in (0.3, 0.4, 0.5)]
            print(
                f"{length:6.1f} {n:7d} | {q[0]:.2f}  {q[1]:.2f}  {q[2]:.2f} | "
                + "  ".join(f"{100 * o:6.1f} %" for o in over)
            )


if __name__ == "__main__":
    main()
