"""PoseNet-style heads on backbone features: position, unit heading, zone logits; the NPP loss."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


class PoseZoneHead(nn.Module):
    """MLP from pooled backbone features to position (2), heading (2, unit length), zone logits."""

    proj_mean: torch.Tensor
    proj: torch.Tensor

    def __init__(
        self,
        in_dim: int,
        n_zones: int,
        hidden: int = 256,
        dropout: float = 0.2,
        proj_dim: int = 256,
    ) -> None:
        super().__init__()
        self.in_dim, self.n_zones, self.hidden, self.proj_dim = in_dim, n_zones, hidden, proj_dim
        # A fixed PCA projection (set by `fit_projection`) keeps head training cheap on 2 cores.
        self.register_buffer("proj_mean", torch.zeros(in_dim))
        self.register_buffer("proj", torch.eye(in_dim, proj_dim))
        self.norm = nn.LayerNorm(proj_dim)
        self.trunk = nn.Sequential(
            nn.Dropout(dropout), nn.Linear(proj_dim, hidden), nn.ReLU(), nn.Dropout(dropout / 2)
        )
        self.position = nn.Linear(hidden, 2)
        self.heading = nn.Linear(hidden, 2)
        self.zone = nn.Linear(hidden, n_zones)
        # NPP loss weights (thesis eq. 5.2), learned with the network.
        self.s_p = nn.Parameter(torch.zeros(()))
        self.s_o = nn.Parameter(torch.zeros(()))

    def fit_projection(self, feats: torch.Tensor, seed: int = 0) -> None:
        """PCA of (a sample of) training features to proj_dim components, whitened."""
        gen = torch.Generator().manual_seed(seed)
        sample = feats[torch.randperm(len(feats), generator=gen)[:4000]].float()
        mean = sample.mean(0)
        q = min(self.proj_dim, sample.shape[0] - 1, sample.shape[1])
        torch.manual_seed(seed)
        _, s, v = torch.pca_lowrank(sample - mean, q=q, center=False, niter=3)
        std = s / max(1.0, (len(sample) - 1) ** 0.5)
        proj = torch.zeros(self.in_dim, self.proj_dim)
        proj[:, :q] = v[:, :q] / torch.clamp(std[:q], min=1e-6)
        self.proj_mean.copy_(mean)
        self.proj.copy_(proj)

    def project(self, feats: torch.Tensor) -> torch.Tensor:
        return (feats - self.proj_mean) @ self.proj

    def forward(self, feats: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        h = self.trunk(self.norm(self.project(feats)))
        heading = F.normalize(self.heading(h), dim=1, eps=1e-6)
        return self.position(h), heading, self.zone(h)


def npp_loss(
    pos_pred: torch.Tensor,
    pos_gt: torch.Tensor,
    ori_pred: torch.Tensor,
    ori_gt: torch.Tensor,
    s_p: torch.Tensor,
    s_o: torch.Tensor,
) -> torch.Tensor:
    """Thesis eq. 5.2, batch mean: e^-s_p·‖P−P̂‖ + s_p + e^-s_o·‖O−Ô‖ + s_o."""
    d_p = torch.linalg.vector_norm(pos_gt - pos_pred, dim=1).mean()
    d_o = torch.linalg.vector_norm(ori_gt - ori_pred, dim=1).mean()
    return torch.exp(-s_p) * d_p + s_p + torch.exp(-s_o) * d_o + s_o


@dataclass
class PosePredictions:
    """Per-frame outputs in store metres."""

    xy: np.ndarray  # [N, 2]
    uv: np.ndarray  # [N, 2] unit
    zone_prob: np.ndarray  # [N, Z]


class PoseModel:
    """A head plus the position normalization it was trained with."""

    def __init__(self, head: PoseZoneHead, pos_mean: np.ndarray, pos_scale: float) -> None:
        self.head = head.eval()
        self.pos_mean = np.asarray(pos_mean, np.float32)
        self.pos_scale = float(pos_scale)

    def predict(self, feats: np.ndarray, batch_size: int = 1024) -> PosePredictions:
        xs, us, zs = [], [], []
        with torch.inference_mode():
            for s in range(0, len(feats), batch_size):
                p, o, z = self.head(
                    torch.from_numpy(np.asarray(feats[s : s + batch_size], np.float32))
                )
                xs.append(p.numpy() * self.pos_scale + self.pos_mean)
                us.append(o.numpy())
                zs.append(torch.softmax(z, dim=1).numpy())
        if not xs:
            z = self.head.n_zones
            return PosePredictions(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, z)))
        return PosePredictions(np.concatenate(xs), np.concatenate(us), np.concatenate(zs))

    def state(self) -> dict[str, object]:
        return {
            "head": self.head.state_dict(),
            "in_dim": self.head.in_dim,
            "n_zones": self.head.n_zones,
            "hidden": self.head.hidden,
            "proj_dim": self.head.proj_dim,
            "pos_mean": self.pos_mean.tolist(),
            "pos_scale": self.pos_scale,
        }

    @classmethod
    def from_state(cls, state: dict[str, object]) -> PoseModel:
        head = PoseZoneHead(
            int(state["in_dim"]),  # type: ignore[call-overload]
            int(state["n_zones"]),  # type: ignore[call-overload]
            int(state["hidden"]),  # type: ignore[call-overload]
            proj_dim=int(state.get("proj_dim", 256)),  # type: ignore[call-overload]
        )
        head.load_state_dict(state["head"])  # type: ignore[arg-type]
        return cls(head, np.asarray(state["pos_mean"], np.float32), float(state["pos_scale"]))  # type: ignore[arg-type]
