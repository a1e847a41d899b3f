"""Rendering conditions of a frame: the mapping day's (nominal) and each test condition's."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from worker.sim import geometry
from worker.sim.render import Conditions, Figure

CONDITION_NAMES = ("lighting", "occluders", "rearranged")


def nominal(
    rng: np.random.Generator,
    run_exposure: float,
    run_wb: np.ndarray,
    speed: float,
    turn: float,
    seed: int,
) -> Conditions:
    """Mapping-day conditions: small exposure jitter, mild noise, motion blur from the motion."""
    return Conditions(
        exposure=float(run_exposure * rng.uniform(0.97, 1.03)),
        white_balance=(float(run_wb[0]), float(run_wb[1]), float(run_wb[2])),
        noise_sigma=2.0,
        speed_mps=float(speed),
        turn_rate_rps=float(turn),
        seed=seed,
    )


def condition_variant(
    name: str,
    base: Conditions,
    rng: np.random.Generator,
    x: float,
    y: float,
    u: float,
    v: float,
    free: tuple[geometry.Grid, np.ndarray],
) -> Conditions:
    """The same frame under a test condition: lighting, occluders or rearranged shelves."""
    if name == "lighting":
        wb = rng.uniform(0.8, 1.2, 3)
        return Conditions(
            **{
                **asdict(base),
                "occluders": (),
                "exposure": float(np.exp(rng.uniform(np.log(0.45), np.log(1.7)))),
                "white_balance": (float(wb[0]), float(wb[1]), float(wb[2])),
                "noise_sigma": 5.0,
            }
        )
    if name == "occluders":
        grid, blocked = free
        figs = []
        for _ in range(int(rng.integers(1, 4))):
            for _try in range(8):
                d = rng.uniform(1.2, 6.0)
                a = np.arctan2(v, u) + rng.uniform(-0.6, 0.6)
                fx, fy = x + d * np.cos(a), y + d * np.sin(a)
                iy, ix = grid.index(np.array([fx]), np.array([fy]))
                if not blocked[iy[0], ix[0]]:
                    kind = "cart" if rng.random() < 0.35 else "shopper"
                    figs.append(
                        Figure(
                            float(fx),
                            float(fy),
                            float(rng.uniform(0, np.pi)),
                            kind,
                            int(rng.integers(6)),
                        )
                    )
                    break
        return Conditions(**{**asdict(base), "occluders": tuple(figs)})
    if name == "rearranged":
        return Conditions(**{**asdict(base), "occluders": (), "rearranged": 0.35})
    raise ValueError(name)
