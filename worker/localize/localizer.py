"""One store model at inference: features, single-frame methods, retrieval and the smoother."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from worker.localize.artifact import ModelArtifact
from worker.localize.backbone import FeatureExtractor, embed, retrieval_embedding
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
        self._smoothers: dict[float, SequenceSmoother] = {}

    def features(self, frames: Sequence[np.ndarray], batch_size: int = 64) -> np.ndarray:
        return embed(self.extractor, frames, self.art.input_hw, batch_size)

    def smoother(self, dt: float) -> SequenceSmoother:
        key = round(dt, 4)
        if key not in self._smoothers:
            ent = self.art.store.entrance
            self._smoothers[key] = SequenceSmoother(
                self.grid,
                self.art.smoother_params,
                dt,
                entrance=(float(ent[0]), float(ent[1])) if ent is not None else None,
            )
        return self._smoothers[key]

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

    def smooth(self, obs: Observations, dt: float) -> SmoothedTrack:
        """Smoothed track whose zone is the store zone containing the smoothed position.

        The posterior's own argmax lives on 0.5 m cells, which blur zone borders; the exact
        polygon test on the refined position agrees with how the ground truth is labelled."""
        track = self.smoother(dt).run(obs)
        exact = zone_of_points(self.art.store, track.xy).astype(np.int64)
        inside = exact >= 0
        track.zone_id[inside] = exact[inside]
        if track.zone_posterior is not None and inside.any():
            rows = np.nonzero(inside)[0]
            track.zone_confidence[rows] = track.zone_posterior[rows, exact[rows]]
        return track
