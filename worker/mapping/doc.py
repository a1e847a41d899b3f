"""The placement document written by `egocart map` (JSON), read by accept, the API and the page.

No OpenCV here: the API process uses it to apply the admin's points.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from backend.domain.spec import StoreSpec
from worker.mapping.checks import Piece
from worker.mapping.placement import Placement, PlanGrids, place_by_points


def placement_json(p: Placement | None) -> dict[str, Any] | None:
    if p is None:
        return None

    def fin(x: float) -> float | None:
        return None if not math.isfinite(x) else round(float(x), 4)

    return {
        "R": [[float(v) for v in row] for row in p.R],
        "t": [float(v) for v in p.t],
        "method": p.method,
        "cost": fin(p.cost),
        "blocked_frac": fin(p.blocked_frac),
        "scan_m": fin(p.scan_m),
        "margin": fin(p.margin) if math.isfinite(p.margin) else ("inf" if p.margin > 0 else None),
        "residual_m": fin(p.residual_m),
    }


def piece_from_doc(d: dict[str, Any]) -> Piece:
    scale = d.get("scale")
    return Piece(
        d["run_id"],
        np.asarray(d["frames"], np.int64),
        np.asarray(d["xy"], np.float64),
        np.asarray(d["uv"], np.float64),
        float("nan") if scale is None else float(scale),
        dict(d.get("checks", {})),
    )


def set_points(
    doc: dict[str, Any],
    piece_id: str,
    pairs: list[tuple[int, float, float]],
    spec: StoreSpec | None = None,
) -> dict[str, Any]:
    """The admin's correction: keyframe -> plan point pairs place (or re-place) a piece."""
    for d in doc["pieces"]:
        if d["id"] == piece_id:
            g = PlanGrids.for_spec(spec) if spec is not None else None
            pl = place_by_points(piece_from_doc(d), pairs, g)
            d["placement"] = placement_json(pl)
            d["placement"]["points"] = [[int(f), float(x), float(y)] for f, x, y in pairs]
            d["status"] = "placed"
            return d
    raise KeyError(f"no piece {piece_id!r} in the placement")


def load_doc(path: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(Path(path).read_text())
    if doc.get("version") != 1 or "pieces" not in doc:
        raise ValueError(f"{path} is not a placement file written by `egocart map`")
    return doc
