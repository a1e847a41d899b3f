"""The PoseNet heads: the thesis' NPP loss, unit headings, and truly pretrained weights."""

from __future__ import annotations

import math

import numpy as np
import torch

from backend.domain.quality import model_trust
from worker.localize.backbone import FEATURE_DIM, FeatureExtractor, load_backbone, preprocess
from worker.localize.model import PoseZoneHead, npp_loss


def test_npp_loss_matches_eq_5_2_by_hand() -> None:
    # Frame 1: position error 5 m (3-4-5), orientation error |(1,0)-(0,1)| = √2.
    # Frame 2: position error 0, orientation error 0.  Batch means: 2.5 m and √2/2.
    pos_pred = torch.tensor([[3.0, 4.0], [1.0, 1.0]])
    pos_gt = torch.tensor([[0.0, 0.0], [1.0, 1.0]])
    ori_pred = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    ori_gt = torch.tensor([[0.0, 1.0], [0.0, 1.0]])
    s_p, s_o = torch.tensor(0.5), torch.tensor(-1.0)
    got = npp_loss(pos_pred, pos_gt, ori_pred, ori_gt, s_p, s_o)
    want = math.exp(-0.5) * 2.5 + 0.5 + math.exp(1.0) * (math.sqrt(2) / 2) - 1.0
    assert abs(float(got) - want) < 1e-5


def test_npp_weights_are_learned() -> None:
    head = PoseZoneHead(8, 3, hidden=16)
    names = {n for n, _ in head.named_parameters()}
    assert {"s_p", "s_o"} <= names


def test_heading_head_outputs_unit_vectors() -> None:
    head = PoseZoneHead(32, 5, hidden=16).eval()
    _, heading, zones = head(torch.randn(64, 32) * 10)
    assert torch.allclose(heading.norm(dim=1), torch.ones(64), atol=1e-5)
    assert zones.shape == (64, 5)


def test_backbone_is_the_imagenet_lite0_from_the_package() -> None:
    net = load_backbone()  # strict load: every key of the package's file must match
    # An untrained BatchNorm has running_var == 1 everywhere; ImageNet statistics do not.
    assert not torch.allclose(net._bn0.running_var, torch.ones_like(net._bn0.running_var))
    # Classifying a smooth image: pretrained logits are far from uniform (untrained fc ~ 0).
    img = np.zeros((224, 224, 3), np.uint8)
    img[:, :, 1] = np.linspace(0, 255, 224)[None, :].astype(np.uint8)
    with torch.inference_mode():
        p = torch.softmax(net(preprocess([img], (224, 224))), 1)
    assert float(p.max()) > 10.0 / 1000
    feats = FeatureExtractor(net)(preprocess([img]))
    assert feats.shape == (1, FEATURE_DIM)


def test_the_fused_backbone_computes_the_packages_features() -> None:
    """Inference folds BatchNorm into the convolutions and merges pads (2x faster on one core):
    on rendered store frames the features match the package's own forward to float rounding."""
    from worker.sim.render import Renderer
    from worker.sim.store import build_demo_store

    store = build_demo_store()
    r = Renderer(store, 320, 240)
    poses = [(3.0, 2.0, 1.0, 0.0), (10.5, 6.0, 0.0, 1.0), (6.0, 12.0, -0.7, -0.7)]
    imgs = [r.render(*p)[0][..., ::-1].copy() for p in poses]
    ex = FeatureExtractor()
    x = preprocess(imgs)
    with torch.inference_mode():
        fused, package = ex(x), ex.reference(x)
    assert fused.shape == package.shape == (3, FEATURE_DIM)
    assert float(package.abs().max()) > 1.0, "real activations, not zeros"
    assert torch.allclose(fused, package, atol=1e-4, rtol=1e-4)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in ex.fused.modules())


def test_metrics_record_the_epochs_that_ran_and_whether_the_model_is_trusted(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A small store trains past the requested epochs to reach min_steps; metrics.json says so
    (it recorded the configured number)."""
    import json

    from worker.localize.dataset import FrameSet
    from worker.sim.geometry import is_free
    from worker.sim.render import Renderer
    from worker.sim.store import build_demo_store
    from worker.train.trainer import TrainConfig, train_store_model

    store = build_demo_store()
    r = Renderer(store, 64, 48)
    rng = np.random.default_rng(0)
    cand = rng.uniform([1, 1], [store.width_m - 1, store.height_m - 1], (400, 2))
    xy = np.array([p for p in cand if is_free(store, p[0], p[1], 0.4)][:40])
    uv = np.tile([1.0, 0.0], (40, 1))
    images = [
        r.render(x, y, u, v)[0][..., ::-1].copy() for (x, y), (u, v) in zip(xy, uv, strict=True)
    ]
    frames = FrameSet(
        xy=xy, uv=uv, zone=np.zeros(40, np.int64), run=np.zeros(40, np.int64), images=images
    )
    cfg = TrainConfig(epochs=2, min_steps=30, augment_copies=1, val_block=5, val_every=4)
    metrics = train_store_model(store, frames, tmp_path / "model", cfg)
    assert metrics["epochs_configured"] == 2
    per_epoch = math.ceil(metrics["train_rows"] / cfg.batch_size)
    assert metrics["epochs"] == math.ceil(30 / per_epoch) > 2
    assert (
        json.loads((tmp_path / "model" / "metrics.json").read_text())["epochs"] == metrics["epochs"]
    )
    # 40 scattered frames cannot place a cart between them: the smoothed held-out blocks say
    # so, and the model is provisional (its sessions would wait for review)
    held, trust = metrics["held_out"], model_trust(metrics)
    assert held["frames"] > 0 and held["pos_median_m"] > 1.0, held
    assert not trust["trusted"] and "m off" in trust["reason"], trust
