"""Training featurizes a store's frames once: a second run on the same frames reads the cache."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.browser.stack import demo_store_dir
from worker.localize.backbone import FeatureExtractor
from worker.localize.dataset import find_split, load_egocart_split
from worker.train.trainer import TrainConfig, _cached_features


class CountingExtractor(FeatureExtractor):
    calls = 0

    def __call__(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        CountingExtractor.calls += 1
        return super().__call__(*args, **kwargs)


def test_second_training_run_reuses_the_backbone_features(tmp_path: Path) -> None:
    frames = load_egocart_split(find_split(demo_store_dir(), "train_set"))
    frames = frames.subset(np.arange(8))
    cfg = TrainConfig(augment_copies=1, cache_dir=tmp_path / "cache")
    ext = CountingExtractor()
    stages: list[str] = []
    clean, aug = _cached_features(
        cfg, frames, ext, np.random.default_rng(0), lambda s, f: stages.append(s)
    )
    first_calls = CountingExtractor.calls
    assert first_calls > 0 and len(list((tmp_path / "cache").glob("features-*.npz"))) == 1
    clean2, aug2 = _cached_features(
        cfg, frames, ext, np.random.default_rng(0), lambda s, f: stages.append(s)
    )
    assert CountingExtractor.calls == first_calls, "the cached run ran the backbone again"
    assert np.array_equal(clean, clean2) and np.array_equal(aug, aug2)
    assert stages[-1] == "features"
    # Other frames are another key: computed, not confused with the cached ones.
    other = frames.subset(np.arange(4))
    clean3, _ = _cached_features(cfg, other, ext, np.random.default_rng(0), lambda s, f: None)
    assert CountingExtractor.calls > first_calls and len(clean3) == 4
