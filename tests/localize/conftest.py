"""A small synthetic store and cart trajectory for smoother and retrieval tests."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from backend.domain.spec import StoreSpec


def aisle_store() -> StoreSpec:
    """20 x 14 m: three long shelves (y 3-4, 7-8, 11-12 between x 3 and 17), four zones."""
    shelves = [
        {"kind": "shelf", "polygon": [(3, y0), (17, y0), (17, y0 + 1), (3, y0 + 1)]}
        for y0 in (3.0, 7.0, 11.0)
    ]
    zones = [
        {
            "id": i,
            "name": f"Zone {i}",
            "department": f"Dept {i}",
            "color": "#336699",
            "polygon": [(5 * i, 0), (5 * i + 5, 0), (5 * i + 5, 14), (5 * i, 14)],
        }
        for i in range(4)
    ]
    return StoreSpec.model_validate(
        {
            "slug": "synthetic",
            "name": "Synthetic",
            "width_m": 20,
            "height_m": 14,
            "obstacles": shelves,
            "zones": zones,
        }
    )


def serpentine(fps: float = 3.0, speed: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Positions and unit headings of a cart driving the aisles y=5.5 and y=9.5 and the cross aisles."""
    way = np.array([(1.5, 1.5), (1.5, 5.5), (18.5, 5.5), (18.5, 9.5), (1.5, 9.5), (1.5, 13.0)])
    pts = [way[0]]
    for a, b in itertools.pairwise(way):
        n = int(np.linalg.norm(b - a) / (speed / fps))
        for i in range(1, n + 1):
            pts.append(a + (b - a) * i / n)
    xy = np.array(pts)
    d = np.gradient(xy, axis=0)
    uv = d / np.linalg.norm(d, axis=1, keepdims=True)
    return xy, uv


@pytest.fixture
def store() -> StoreSpec:
    return aisle_store()


@pytest.fixture
def track() -> tuple[np.ndarray, np.ndarray]:
    return serpentine()
