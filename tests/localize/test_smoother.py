"""The sequence smoother turns jumpy per-frame estimates into a cart path that stays on the floor."""

from __future__ import annotations

import numpy as np

from worker.localize.geometry import inside_obstacle, rasterize
from worker.localize.smoother import Observations, SequenceSmoother, SmootherParams


def _noisy_observations(xy: np.ndarray, uv: np.ndarray, seed: int = 0) -> Observations:
    rng = np.random.default_rng(seed)
    n = len(xy)
    reg = xy + rng.normal(0, 0.5, xy.shape)
    # A third of the frames confuse the aisle with the look-alike one 4 m away.
    jump = rng.random(n) < 0.33
    reg[jump, 1] += np.where(xy[jump, 1] < 7.5, 4.0, -4.0)
    ang = np.arctan2(uv[:, 1], uv[:, 0]) + rng.normal(0, 0.15, n)
    flip = rng.random(n) < 0.15
    ang[flip] += np.pi
    ruv = np.stack([np.cos(ang), np.sin(ang)], 1)
    k = 3
    cand = reg[:, None, :] + rng.normal(0, 0.4, (n, k, 2))
    return Observations(
        reg_xy=reg,
        reg_uv=ruv,
        zone_prob=np.full((n, 4), 0.25),
        cand_xy=cand,
        cand_uv=np.repeat(ruv[:, None, :], k, 1),
        cand_sim=np.tile(np.array([0.9, 0.89, 0.88]), (n, 1)),
    )


def test_smoother_beats_jumpy_frames_and_stays_out_of_shelves(store, track) -> None:
    xy, uv = track
    obs = _noisy_observations(xy, uv)
    smoother = SequenceSmoother(
        rasterize(store, 0.5), SmootherParams(sigma_reg_m=0.6, sigma_ret_m=0.6), dt=1 / 3
    )
    out = smoother.run(obs)

    raw_err = np.linalg.norm(obs.reg_xy - xy, axis=1).mean()
    err = np.linalg.norm(out.xy - xy, axis=1).mean()
    assert err < 0.5 * raw_err, (err, raw_err)
    assert not inside_obstacle(store, out.xy).any()
    assert np.allclose(np.linalg.norm(out.uv, axis=1), 1.0, atol=1e-6)
    cos = np.clip((out.uv * uv).sum(1), -1, 1)
    assert np.degrees(np.arccos(cos)).mean() < 20
    assert (out.position_sigma_m > 0).all()
    truth_zone = np.clip((xy[:, 0] // 5).astype(int), 0, 3)
    assert (out.zone_id == truth_zone).mean() > 0.9
    assert ((out.zone_confidence > 0) & (out.zone_confidence <= 1 + 1e-9)).all()


def test_blocks_give_the_same_path_as_one_pass(store, track) -> None:
    xy, uv = track
    obs = _noisy_observations(xy, uv, seed=1)
    grid = rasterize(store, 0.5)
    whole = SequenceSmoother(grid, SmootherParams(), dt=1 / 3).run(obs)
    blocked = SequenceSmoother(grid, SmootherParams(block_frames=40), dt=1 / 3).run(obs)
    assert np.linalg.norm(whole.xy - blocked.xy, axis=1).mean() < 0.5
