"""The sequence smoother turns jumpy per-frame estimates into a cart path that stays on the floor."""

from __future__ import annotations

from pathlib import Path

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


def _mass_at(smoother: SequenceSmoother, a, ys: tuple[float, float]) -> float:  # type: ignore[no-untyped-def]
    gy = smoother.gy.numpy()
    band = (gy >= ys[0]) & (gy < ys[1])
    return float(a.sum(0).numpy()[band].sum() / a.sum())


def test_probability_never_tunnels_through_a_shelf(store) -> None:
    """A cart beside a thin shelf reaches the aisle behind it only around the shelf's end."""
    import torch

    thin = store.model_copy(deep=True)
    for ob in thin.obstacles:  # 0.5 m shelves: one blocked cell on the 0.5 m grid
        (x0, y0), (x1, _), _, _ = ob.polygon
        ob.polygon = [(x0, y0), (x1, y0), (x1, y0 + 0.5), (x0, y0 + 0.5)]
    grid = rasterize(thin, 0.5)
    for no_tunnel, crosses in ((True, False), (False, True)):
        sm = SequenceSmoother(grid, SmootherParams(no_tunnel=no_tunnel), dt=1 / 3)
        a = torch.zeros(sm.p.n_heading, *grid.free.shape)
        iy, ix = grid.cell_of(np.array([[10.0, 6.75]]))  # against the shelf y 7-7.5, mid-aisle
        a[:, iy[0], ix[0]] = 1.0
        for _ in range(3):  # one second at 3 fps; the shelf's end is 7 m away
            a = sm._move(sm._turn(a))
        beyond = _mass_at(sm, a, (7.5, 11.0))
        assert (beyond > 1e-6) == crosses, (no_tunnel, beyond)


def test_the_hop_option_lets_a_belief_an_aisle_off_reach_the_aisle_behind_the_shelf(store) -> None:
    """With hop_rate_per_s (off in the product: it made look-alike aisles worse on validation
    sessions, docs/demo-store-layouts.md) some mass crosses the shelf within a second, and the
    backward pass uses the exact adjoint of the forward step."""
    import torch

    grid = rasterize(store, 0.5)
    sm = SequenceSmoother(grid, SmootherParams(hop_rate_per_s=0.05, hop_sigma_m=2.5), dt=1 / 3)
    a = torch.zeros(sm.p.n_heading, *grid.free.shape)
    iy, ix = grid.cell_of(np.array([[10.0, 6.0]]))
    a[:, iy[0], ix[0]] = 1.0
    n = 3
    obs = Observations(
        reg_xy=np.zeros((n, 2)),
        reg_uv=np.tile([1.0, 0.0], (n, 1)),
        zone_prob=np.full((n, 4), 0.25),
        cand_xy=np.zeros((n, 1, 2)),
        cand_uv=np.tile([1.0, 0.0], (n, 1, 1)),
        cand_sim=np.full((n, 1), 0.9),
    )
    plain = SequenceSmoother(grid, SmootherParams(), dt=1 / 3)
    behind = {}
    for name, smoother in (("hop", sm), ("plain", plain)):
        b = a.clone()
        for t in range(1, n):
            b = smoother._step(b, obs, t)
        behind[name] = _mass_at(smoother, b, (8.0, 11.0))  # the aisle behind the shelf y 7-8
    assert behind["hop"] > 1e-4 and behind["plain"] == 0.0, behind
    rng = torch.Generator().manual_seed(0)
    x = torch.rand(a.shape, generator=rng) * sm.free
    y = torch.rand(a.shape, generator=rng) * sm.free
    left = float((sm._step(x, obs, 1) * y).sum())
    right = float((x * sm._step_adjoint(y, obs, 1)).sum())
    assert abs(left - right) <= 1e-5 * abs(left)


def test_a_cart_standing_still_adds_little_evidence(store, track) -> None:
    """Sixty identical frames of a wrong place must not outvote the path that led there."""
    xy, uv = track
    n_move = 40
    stop = np.repeat(xy[n_move - 1 : n_move], 60, 0)
    path = np.concatenate([xy[:n_move], stop])
    head = np.concatenate([uv[:n_move], np.repeat(uv[n_move - 1 : n_move], 60, 0)])
    obs = _noisy_observations(path, head, seed=3)
    wrong = path[n_move - 1] + np.array([0.0, 4.0])  # the look-alike aisle behind the shelf
    obs.reg_xy[n_move:] = wrong
    obs.cand_xy[n_move:] = wrong
    sims = np.full(len(path), 0.9)
    sims[n_move:] = 0.999  # the embedding barely changes while the cart stands
    grid = rasterize(store, 0.5)
    params = SmootherParams(sigma_reg_m=0.6, sigma_ret_m=0.6)
    sm = SequenceSmoother(grid, params, dt=1 / 3)
    assert sm.evidence_weight(obs, 5) == 1.0
    tempered = sm.run(Observations(**{**obs.__dict__, "frame_sim": sims}))
    naive = sm.run(obs)  # no frame similarities: every frame counts fully
    at_stop = slice(n_move + 5, None)
    err_t = np.linalg.norm(tempered.xy[at_stop] - path[at_stop], axis=1).mean()
    err_n = np.linalg.norm(naive.xy[at_stop] - path[at_stop], axis=1).mean()
    assert err_t < 1.0 < err_n, (err_t, err_n)


def test_sessions_start_at_the_entrance_when_the_first_frames_say_nothing(store) -> None:
    grid = rasterize(store, 0.5)
    n = 3
    blank = Observations(
        reg_xy=np.full((n, 2), 10.0),
        reg_uv=np.tile([1.0, 0.0], (n, 1)),
        zone_prob=np.full((n, 4), 0.25),
        cand_xy=np.full((n, 1, 2), 10.0),
        cand_uv=np.tile([1.0, 0.0], (n, 1, 1)),
        cand_sim=np.full((n, 1), 0.5),
    )
    flat = SmootherParams(w_reg=0.0, w_ret=0.0, floor=1.0)  # observations carry no information
    out = SequenceSmoother(grid, flat, dt=1 / 3, entrance=(1.5, 1.5)).run(blank)
    assert np.linalg.norm(out.xy[0] - [1.5, 1.5]) < 1.5


def test_a_view_the_index_has_no_twin_of_leans_on_posenet(store, track) -> None:
    """A shopper stopped facing a shelf: retrieval still returns candidates, here all from the
    look-alike aisle 4 m away at a low similarity, while PoseNet sees the right aisle. With the
    store's own similarity range the smoother stays in the right aisle; trusting retrieval as
    much as for a close twin (the weights training gives: w_ret 0.97) follows it next door."""
    xy, uv = track
    rng = np.random.default_rng(5)
    n = len(xy)
    k = 3
    odd = slice(60, 100)  # 13 s along the aisle at y 9.5
    reg = xy + rng.normal(0, 0.3, xy.shape)
    cand = xy[:, None, :] + rng.normal(0, 0.2, (n, k, 2))
    cand[odd] += np.array([0.0, -4.0])  # the aisle at y 5.5, behind the shelf
    sim = np.tile(np.array([0.93, 0.92, 0.91]), (n, 1))
    sim[odd] = [0.70, 0.69, 0.69]  # below the store's 5th percentile
    obs = Observations(
        reg_xy=reg,
        reg_uv=uv,
        zone_prob=np.full((n, 4), 0.25),
        cand_xy=cand,
        cand_uv=np.repeat(uv[:, None, :], k, 1),
        cand_sim=sim,
    )
    grid = rasterize(store, 0.5)
    trained = {"sigma_reg_m": 3.0, "sigma_ret_m": 0.5, "w_reg": 0.03, "w_ret": 0.97}
    errs = {}
    for trust in (True, False):
        params = SmootherParams(**trained, ret_trust=trust, ret_trust_lo=0.74, ret_trust_hi=0.91)
        out = SequenceSmoother(grid, params, dt=1 / 3).run(obs)
        errs[trust] = np.linalg.norm(out.xy - xy, axis=1)
    assert errs[True][odd].mean() < 1.0 < 2.0 < errs[False][odd].mean(), errs
    # where retrieval has close twins nothing changes (away from that stretch: the track that
    # went next door needs a few seconds to come back around the shelf's end)
    fine = np.r_[0:55, 120:n]
    assert np.allclose(errs[True][fine], errs[False][fine], atol=0.3)


def test_a_model_takes_retrievals_trust_range_from_its_own_held_out_frames() -> None:
    from worker.localize.artifact import ModelArtifact

    stats = {"sim_q5": 0.74, "sim_q50": 0.91}
    art = ModelArtifact.__new__(ModelArtifact)
    on = {**SmootherParams().to_dict(), "ret_trust": True}
    art.config = {"smoother": on, "ood": {"stats": stats}}
    p = art.smoother_params
    assert (p.ret_trust_lo, p.ret_trust_hi) == (0.74, 0.91)
    art.config["smoother"] = SmootherParams().to_dict()  # the default: off, nothing filled
    assert not art.smoother_params.ret_trust and art.smoother_params.ret_trust_hi == 0.0
    art.config = {"smoother": on}  # no recorded range (older models): nothing to trust by
    assert art.smoother_params.ret_trust_hi == 0.0


def test_a_model_with_smoother_settings_this_version_does_not_know_is_refused_in_words() -> None:
    """A model trained by another version (a smoother setting added since) is refused with a
    message a person can act on, not a TypeError halfway through a job."""
    import pytest

    from worker.localize.artifact import ModelArtifact
    from worker.localize.errors import LocalizationError

    art = ModelArtifact.__new__(ModelArtifact)
    art.path = Path("models/demo/v7")
    art.config = {"smoother": {**SmootherParams().to_dict(), "belief_floor": 0.0}}
    with pytest.raises(LocalizationError, match=r"another version.*belief_floor.*Train"):
        _ = art.smoother_params
