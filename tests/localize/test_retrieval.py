"""k-NN retrieval and its temporal constraint."""

from __future__ import annotations

import numpy as np

from worker.localize.retrieval import RetrievalIndex, nn_temporal, resolve_temporal


def _index(n: int = 400, seed: int = 0) -> tuple[RetrievalIndex, np.ndarray]:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 30, (n, 2))
    emb = rng.normal(size=(n, 16)).astype(np.float32)
    emb /= np.linalg.norm(emb, axis=1, keepdims=True)
    ang = rng.uniform(-np.pi, np.pi, n)
    uv = np.stack([np.cos(ang), np.sin(ang)], 1)
    return RetrievalIndex(emb, xy, uv, np.zeros(n, np.int64)), emb


def test_cosine_knn_finds_the_query_itself_first() -> None:
    index, emb = _index()
    idx, sim = index.knn(emb[[5, 17, 300]], 4)
    assert idx[:, 0].tolist() == [5, 17, 300]
    assert np.allclose(sim[:, 0], 1.0, atol=1e-5)
    assert (np.diff(sim, axis=1) <= 1e-6).all()


def test_temporal_constraint_never_jumps_more_than_4_m() -> None:
    index, emb = _index()
    rng = np.random.default_rng(1)
    # Queries resemble random far-apart training frames: unconstrained 1-NN jumps all over.
    q = emb[rng.integers(0, len(index), 200)] + rng.normal(0, 0.3, (200, 16))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    free = index.xy[index.knn(q, 1)[0][:, 0]]
    assert np.linalg.norm(np.diff(free, axis=0), axis=1).max() > 10
    xy, uv = resolve_temporal(index, nn_temporal(index, q, radius_m=4.0))
    assert np.linalg.norm(np.diff(xy, axis=0), axis=1).max() <= 4.0 + 1e-9
    assert np.allclose(np.linalg.norm(uv, axis=1), 1.0)
