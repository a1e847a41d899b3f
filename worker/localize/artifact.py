"""A model version directory: heads, retrieval index, the store it was trained for, metrics."""

from __future__ import annotations

import json
from dataclasses import dataclass, fields, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import torch

from backend.domain.spec import StoreSpec
from worker.localize.errors import LocalizationError
from worker.localize.evidence import OodModel, fit_ood_from_index
from worker.localize.model import PoseModel
from worker.localize.retrieval import RetrievalIndex
from worker.localize.smoother import SmootherParams

HEADS = "heads.pt"
INDEX = "index.npz"
STORE = "store.json"
CONFIG = "config.json"
METRICS = "metrics.json"


@dataclass
class ModelArtifact:
    """Everything `localize_video` needs, loaded from one directory."""

    path: Path
    pose: PoseModel
    index: RetrievalIndex
    store: StoreSpec
    config: dict[str, Any]
    metrics: dict[str, Any]

    @property
    def input_hw(self) -> tuple[int, int]:
        h, w = self.config["input_hw"]
        return (int(h), int(w))

    @property
    def smoother_params(self) -> SmootherParams:
        """The smoother's parameters; retrieval's trust range (SmootherParams.ret_trust) comes
        from the store's own held-out similarities whenever the config does not fix it."""
        known = {f.name for f in fields(SmootherParams)}
        unknown = sorted(set(self.config["smoother"]) - known)
        if unknown:
            # a model from a newer version: its smoother would run without settings it relies on
            raise LocalizationError(
                f"the model at {self.path} was trained by another version of EgoCart: its "
                f"smoother settings {', '.join(unknown)} are unknown to this one. Train the "
                "store's model again with this version, or run the version that trained it."
            )
        p = SmootherParams(**self.config["smoother"])
        stats = self.config.get("ood", {}).get("stats", {})
        if p.ret_trust and p.ret_trust_hi <= p.ret_trust_lo and {"sim_q5", "sim_q50"} <= set(stats):
            lo, hi = float(stats["sim_q5"]), float(stats["sim_q50"])
            p = replace(p, ret_trust_lo=lo, ret_trust_hi=hi)
        return p

    @cached_property
    def ood(self) -> OodModel:
        """Out-of-store thresholds recorded at training; for a model trained before they were
        recorded, estimated once from its retrieval index (similarity only, logged warning)."""
        if "ood" in self.config:
            return OodModel.from_dict(self.config["ood"])
        return fit_ood_from_index(self.index.emb)

    @property
    def grid_res(self) -> float:
        return float(self.config.get("grid_res_m", 0.5))


def save_artifact(
    path: Path,
    *,
    pose: PoseModel,
    index: RetrievalIndex,
    store: StoreSpec,
    config: dict[str, Any],
    metrics: dict[str, Any],
) -> Path:
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    torch.save(pose.state(), path / HEADS)
    index.save(str(path / INDEX))
    store.dump(path / STORE)
    (path / CONFIG).write_text(json.dumps(config, indent=2, sort_keys=True) + "\n")
    (path / METRICS).write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    return path


def load_artifact(path: Path) -> ModelArtifact:
    """Load a model directory, or raise LocalizationError saying what is missing."""
    path = Path(path)
    if not path.is_dir():
        raise LocalizationError(
            f"model directory not found: {path}; train one with `egocart train`"
        )
    missing = [n for n in (HEADS, INDEX, STORE, CONFIG) if not (path / n).exists()]
    if missing:
        raise LocalizationError(
            f"model directory {path} is incomplete (missing {', '.join(missing)})"
        )
    state = torch.load(path / HEADS, map_location="cpu", weights_only=False)
    metrics = json.loads((path / METRICS).read_text()) if (path / METRICS).exists() else {}
    art = ModelArtifact(
        path=path,
        pose=PoseModel.from_state(state),
        index=RetrievalIndex.load(str(path / INDEX)),
        store=StoreSpec.load(path / STORE),
        config=json.loads((path / CONFIG).read_text()),
        metrics=metrics,
    )
    if "smoother" in art.config:  # settings this version cannot run say so now, not after decoding
        _ = art.smoother_params
    return art
