"""k-NN image retrieval over backbone embeddings (cosine), with the thesis' temporal constraint."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class RetrievalIndex:
    """L2-normalized training embeddings with their poses and zones."""

    emb: np.ndarray  # [M, D] float32 (or float16 on disk), unit rows
    xy: np.ndarray  # [M, 2]
    uv: np.ndarray  # [M, 2]
    zone: np.ndarray  # [M]

    def __len__(self) -> int:
        return len(self.xy)

    def similarity(self, q: np.ndarray) -> np.ndarray:
        """Cosine similarity [N, M] of unit query rows against the index."""
        return np.asarray(q, np.float32) @ np.asarray(self.emb, np.float32).T

    def knn(self, q: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Top-k indices and similarities [N, k], best first."""
        k = min(k, len(self))
        out_i = np.empty((len(q), k), np.int64)
        out_s = np.empty((len(q), k), np.float32)
        for s in range(0, len(q), 256):
            sim = self.similarity(q[s : s + 256])
            idx = np.argpartition(-sim, k - 1, axis=1)[:, :k]
            ss = np.take_along_axis(sim, idx, 1)
            order = np.argsort(-ss, axis=1)
            out_i[s : s + len(sim)] = np.take_along_axis(idx, order, 1)
            out_s[s : s + len(sim)] = np.take_along_axis(ss, order, 1)
        return out_i, out_s

    def save(self, path: str) -> None:
        np.savez_compressed(
            path, emb=self.emb.astype(np.float16), xy=self.xy, uv=self.uv, zone=self.zone
        )

    @classmethod
    def load(cls, path: str) -> RetrievalIndex:
        d = np.load(path)
        return cls(d["emb"].astype(np.float32), d["xy"], d["uv"], d["zone"])


def nn_temporal(index: RetrievalIndex, q: np.ndarray, radius_m: float = 4.0) -> np.ndarray:
    """1-NN per frame, searching only training frames within radius_m of the previous estimate.

    The first frame is searched unconstrained. When no training frame lies within the radius the
    previous estimate is kept, so consecutive estimates never jump more than radius_m.
    Returns the chosen index row per frame, -1 where the previous estimate was kept.
    """
    out = np.empty(len(q), np.int64)
    prev: np.ndarray | None = None
    for s in range(0, len(q), 256):
        sim = index.similarity(q[s : s + 256])
        for j in range(len(sim)):
            row = sim[j]
            if prev is None:
                best = int(np.argmax(row))
            else:
                near = np.linalg.norm(index.xy - prev, axis=1) <= radius_m
                if not near.any():
                    out[s + j] = -1
                    continue
                masked = np.where(near, row, -np.inf)
                best = int(np.argmax(masked))
            out[s + j] = best
            prev = index.xy[best]
    return out


def resolve_temporal(index: RetrievalIndex, chosen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Poses for nn_temporal's output, carrying the previous estimate forward where it is -1."""
    xy = np.zeros((len(chosen), 2))
    uv = np.zeros((len(chosen), 2))
    last = -1
    for i, c in enumerate(chosen):
        if c >= 0:
            last = int(c)
        if last >= 0:
            xy[i], uv[i] = index.xy[last], index.uv[last]
    return xy, uv
