"""One store model at inference: features, single-frame methods, retrieval and the smoother."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import torch

from backend.domain.quality import UNLOCALIZED_SIGMA_M
from worker.localize.artifact import ModelArtifact
from worker.localize.backbone import FeatureExtractor, embed, retrieval_embedding
from worker.localize.calibration import apply_calibration
from worker.localize.evidence import (
    BRIDGE_SECONDS,
    CONSISTENCY_MIN_FRAMES,
    REMAINDER_MIN_FRAMES,
    frame_evidence,
    long_runs,
    path_consistency,
    running_median,
)
from worker.localize.geometry import StoreGrid, rasterize, zone_of_points
from worker.localize.model import PosePredictions
from worker.localize.smoother import Observations, SequenceSmoother, SmoothedTrack

N_CANDIDATES = 8


class Localizer:
    """Loads the backbone once; reuse it for many videos of the same store."""

    def __init__(self, artifact: ModelArtifact, extractor: FeatureExtractor | None = None) -> None:
        torch.set_num_threads(max(1, min(torch.get_num_threads(), 2)))
        self.art = artifact
        self.extractor = extractor or FeatureExtractor()
        self.grid: StoreGrid = rasterize(artifact.store, artifact.grid_res)
        self._smoothers: dict[tuple[float, bool], SequenceSmoother] = {}
        # The zone-confidence map fitted on validation blocks at training (None: raw posterior).
        self.calibration: dict[str, Any] | None = artifact.config.get("calibration")

    def features(self, frames: Sequence[np.ndarray], batch_size: int = 64) -> np.ndarray:
        return embed(self.extractor, frames, self.art.input_hw, batch_size)

    def smoother(self, dt: float, from_entrance: bool = True) -> SequenceSmoother:
        """The smoother for a frame step; from_entrance=False for a track that resumes after an
        unlocalized stretch (the cart can be anywhere then, not at the entrance)."""
        key = (round(dt, 4), from_entrance)
        if key not in self._smoothers:
            ent = self.art.store.entrance if from_entrance else None
            self._smoothers[key] = SequenceSmoother(
                self.grid,
                self.art.smoother_params,
                dt,
                entrance=(float(ent[0]), float(ent[1])) if ent is not None else None,
            )
        return self._smoothers[key]

    def out_of_store(self, obs: Observations) -> np.ndarray:
        """Per frame: True where the frame does not look like this store (see evidence.py)."""
        if len(obs.reg_xy) == 0:
            return np.zeros(0, bool)
        sim, dis = frame_evidence(obs.reg_xy, obs.cand_xy, obs.cand_sim)
        return self.art.ood.flags(sim, dis)

    def path_consistency(self, track: SmoothedTrack, rows: np.ndarray) -> float:
        """The track's normalized consistency over `rows` (see evidence.path_consistency)."""
        n_states = float(self.grid.free.sum()) * self.art.smoother_params.n_heading
        c = track.consistency if track.consistency is not None else np.zeros(len(rows))
        return path_consistency(c, n_states, rows)

    def observations(self, feats: np.ndarray) -> tuple[PosePredictions, Observations, np.ndarray]:
        """Single-frame predictions plus the smoother's inputs; also returns top-k indices."""
        pose = self.art.pose.predict(feats)
        q = retrieval_embedding(feats)
        idx, sim = self.art.index.knn(q, N_CANDIDATES)
        obs = Observations(
            reg_xy=pose.xy,
            reg_uv=pose.uv,
            zone_prob=pose.zone_prob,
            cand_xy=self.art.index.xy[idx],
            cand_uv=self.art.index.uv[idx],
            cand_sim=sim,
            frame_sim=np.concatenate([[0.0], np.sum(q[1:] * q[:-1], axis=1)]) if len(q) else None,
        )
        return pose, obs, idx

    def smooth(self, obs: Observations, dt: float, judge_video: bool = True) -> SmoothedTrack:
        """Smoothed track whose zone is the store zone containing the smoothed position.

        The posterior's own argmax lives on 0.5 m cells, which blur zone borders; the exact
        polygon test on the refined position agrees with how the ground truth is labelled.

        Frames that do not look like the store carry no evidence: a short stretch of them (up to
        BRIDGE_SECONDS) is bridged by the smoother with flat, uninformative emissions; a longer
        one is cut out and written unlocalized (zone -1, confidence 0, position sigma
        UNLOCALIZED_SIGMA_M, the last localized position held), and the track resumes after it
        from a uniform prior.

        With judge_video (a whole video; not for short validation blocks), a video of at least
        CONSISTENCY_MIN_FRAMES localized frames whose track consistency is below the store's own
        floor (OodModel.path_min, recorded at training) does not follow a path through this
        store, and one whose heads disagree (median) more than the store's own frames allow
        (OodModel.heads_max) does not look like this store to both heads: either way all its
        frames are written unlocalized. A video of CONSISTENCY_MIN_FRAMES frames or more that
        keeps fewer localized (from REMAINDER_MIN_FRAMES up) has that remainder judged by the
        heads test alone."""
        n = len(obs.reg_xy)
        # the per-frame evidence, once: the frame flags and the whole-video heads test read it
        if n:
            sim, dis = frame_evidence(obs.reg_xy, obs.cand_xy, obs.cand_sim)
            flags = self.art.ood.flags(sim, dis)
        else:
            dis, flags = np.zeros(0), np.zeros(0, bool)
        bridge = max(1, round(BRIDGE_SECONDS / max(dt, 1e-6)))
        cut = long_runs(flags, bridge + 1)
        short = flags & ~cut
        obs = self._flatten(obs, short)
        track = SmoothedTrack(
            xy=np.zeros((n, 2)),
            uv=np.tile([1.0, 0.0], (n, 1)),
            zone_id=np.full(n, -1, np.int64),
            zone_confidence=np.zeros(n),
            position_sigma_m=np.full(n, UNLOCALIZED_SIGMA_M),
            zone_posterior=np.zeros((n, len(self.art.store.zones))),
            consistency=np.zeros(n),
        )
        for s, e in _segments(~cut):
            part = self.smoother(dt, from_entrance=s == 0).run(_slice(obs, s, e))
            track.xy[s:e], track.uv[s:e] = part.xy, part.uv
            track.zone_id[s:e] = part.zone_id
            track.zone_confidence[s:e] = part.zone_confidence
            track.position_sigma_m[s:e] = part.position_sigma_m
            if part.zone_posterior is not None and track.zone_posterior is not None:
                track.zone_posterior[s:e] = part.zone_posterior
            if part.consistency is not None and track.consistency is not None:
                track.consistency[s:e] = part.consistency
        kept = int((~cut).sum())
        whole = kept >= CONSISTENCY_MIN_FRAMES
        # a video long enough to judge whose frames mostly failed the frame test: what is left
        # gets no benefit of the doubt, the heads test judges it too (not the path test: the
        # track restarts after every cut, so a short remainder's consistency means little)
        rest = n >= CONSISTENCY_MIN_FRAMES and REMAINDER_MIN_FRAMES <= kept < CONSISTENCY_MIN_FRAMES
        if judge_video and (whole or rest):
            floor = self.art.ood.path_min
            pc = self.path_consistency(track, ~cut) if whole else None
            track.path_consistency = pc
            wd = running_median(dis, self.art.ood.window)
            track.heads_disagreement = float(np.median(wd[~cut]))
            ceiling = self.art.ood.heads_max()
            if (floor is not None and pc is not None and pc < floor) or (
                ceiling is not None and track.heads_disagreement > ceiling
            ):
                cut = np.ones(n, bool)
        track.out_of_store = flags | cut
        self._hold_unlocalized(track, cut)
        loc = ~cut
        exact = zone_of_points(self.art.store, track.xy).astype(np.int64)
        inside = (exact >= 0) & loc
        track.zone_id[inside] = exact[inside]
        if track.zone_posterior is not None and inside.any():
            rows = np.nonzero(inside)[0]
            track.zone_confidence[rows] = track.zone_posterior[rows, exact[rows]]
        track.zone_confidence[loc] = apply_calibration(self.calibration, track.zone_confidence[loc])
        track.zone_id[cut] = -1
        track.zone_confidence[cut] = 0.0
        track.position_sigma_m[cut] = UNLOCALIZED_SIGMA_M
        return track

    @staticmethod
    def _flatten(obs: Observations, rows: np.ndarray) -> Observations:
        """Observations whose `rows` carry (almost) no evidence: a uniform zone classifier, equal
        candidate weights and a "repeated view" similarity, which the smoother tempers to its
        minimum weight and treats as a cart holding its place."""
        if not rows.any():
            return obs
        zp = obs.zone_prob.copy()
        zp[rows] = 1.0 / zp.shape[1]
        cs = obs.cand_sim.copy()
        cs[rows] = cs[rows].mean(axis=1, keepdims=True)
        fs = obs.frame_sim.copy() if obs.frame_sim is not None else np.zeros(len(zp))
        fs[rows] = 1.0
        return replace(obs, zone_prob=zp, cand_sim=cs, frame_sim=fs)

    def _hold_unlocalized(self, track: SmoothedTrack, cut: np.ndarray) -> None:
        """Unlocalized frames hold the last localized pose (the next one at the start; the
        store's entrance, or its centre, when nothing was localized)."""
        if not cut.any():
            return
        good = np.nonzero(~cut)[0]
        if len(good) == 0:
            ent = self.art.store.entrance
            c = (
                (float(ent[0]), float(ent[1]))
                if ent is not None
                else (self.art.store.width_m / 2, self.art.store.height_m / 2)
            )
            track.xy[:] = self.grid.snap_to_free(np.array([c]))[0]
            return
        src = np.searchsorted(good, np.arange(len(cut)), side="right") - 1
        src = np.where(src < 0, good[0], good[np.clip(src, 0, len(good) - 1)])
        track.xy[cut] = track.xy[src[cut]]
        track.uv[cut] = track.uv[src[cut]]


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of each run of True."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.nonzero(d == 1)[0].tolist(), np.nonzero(d == -1)[0].tolist(), strict=True))


def _slice(obs: Observations, s: int, e: int) -> Observations:
    fs = None if obs.frame_sim is None else obs.frame_sim[s:e].copy()
    if fs is not None and len(fs):
        fs[0] = 0.0  # a track that resumes starts from a fresh view
    return Observations(
        reg_xy=obs.reg_xy[s:e],
        reg_uv=obs.reg_uv[s:e],
        zone_prob=obs.zone_prob[s:e],
        cand_xy=obs.cand_xy[s:e],
        cand_uv=obs.cand_uv[s:e],
        cand_sim=obs.cand_sim[s:e],
        frame_sim=fs,
    )
