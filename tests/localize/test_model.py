"""The PoseNet heads: the thesis' NPP loss, unit headings, and truly pretrained weights."""

from __future__ import annotations

import math

import numpy as np
import torch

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
