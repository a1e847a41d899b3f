"""Ground truth and predictions put a pose in the same zone: one rule, pinned on borders too."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from backend.analytics.synthetic import GridStore
from backend.domain import zones
from backend.domain.spec import StoreSpec
from worker.localize import geometry as predicted
from worker.sim import geometry as truth
from worker.sim.store import build_demo_store


@pytest.fixture(scope="module")
def spec() -> StoreSpec:
    return build_demo_store()


def _points(spec: StoreSpec, n: int = 10_000, seed: int = 0) -> tuple[np.ndarray, int]:
    """Every zone vertex, a third on zone borders (these first: their count is returned too),
    some off the floor, the rest uniform on the floor."""
    rng = np.random.default_rng(seed)
    verts = np.array([p for z in spec.zones for p in z.polygon], np.float64)
    edges = [
        (np.array(a), np.array(b))
        for z in spec.zones
        for a, b in zip(z.polygon, [*z.polygon[1:], z.polygon[0]], strict=True)
    ]
    n_border = n // 3
    pick = rng.integers(0, len(edges), n_border)
    s = rng.random(n_border)[:, None]
    # Snap to a 1 cm lattice so many border points are exactly representable and shared.
    a = np.array([edges[i][0] for i in pick])
    on_edges = a + (np.array([edges[i][1] for i in pick]) - a) * np.round(s * 100) / 100
    off = rng.uniform([-1.0, -1.0], [spec.width_m + 1, spec.height_m + 1], (200, 2))
    n_rand = n - n_border - len(verts) - len(off)
    inner = rng.uniform([0, 0], [spec.width_m, spec.height_m], (n_rand, 2))
    pts = np.concatenate([verts, on_edges, off, inner])
    assert len(pts) == n
    return pts, len(verts) + n_border


def _interior_zone(spec: StoreSpec, xy: np.ndarray) -> np.ndarray:
    """Independent reference (OpenCV): the zone whose *interior* holds each point, else -1."""
    out = np.full(len(xy), -1, np.int64)
    for z in sorted(spec.zones, key=lambda z: z.id, reverse=True):
        poly = np.asarray(z.polygon, np.float64).reshape(-1, 1, 2).astype(np.float32)
        for i, (x, y) in enumerate(xy):
            if cv2.pointPolygonTest(poly, (float(x), float(y)), False) > 0:
                out[i] = z.id
    return out


def test_truth_and_prediction_label_10000_points_alike(spec: StoreSpec) -> None:
    pts, _ = _points(spec)
    gt = truth.zone_of(spec, pts[:, 0], pts[:, 1])
    pred = predicted.zone_of_points(spec, pts)
    assert gt.dtype == pred.dtype == np.int16
    np.testing.assert_array_equal(gt, pred)
    # Both sides call the one implementation, so a later copy cannot drift silently.
    assert truth.zone_of is zones.zone_of
    assert predicted.zone_of_points is zones.zone_of_points


def test_borders_and_vertices_follow_the_half_open_rule(spec: StoreSpec) -> None:
    """The demo zones are axis-aligned, so "left/bottom border in, right/top out" means: a
    point has the zone whose interior holds the point nudged up and right by a hair."""
    pts, n_exact = _points(spec, seed=1)
    got = zones.zone_of_points(spec, pts)
    nudge = np.zeros_like(pts)
    nudge[:n_exact] = 1e-4  # border and vertex points only; 1e-4 m survives OpenCV's float32
    want = _interior_zone(spec, pts + nudge)
    np.testing.assert_array_equal(got, want)
    inside = (
        (pts[:, 0] >= 0)
        & (pts[:, 1] >= 0)
        & (pts[:, 0] < spec.width_m)
        & (pts[:, 1] < spec.height_m)
    )
    # The demo zones tile the floor: every floor point has a zone, nothing off it has one.
    assert (got[inside] >= 0).all()
    assert (got[~inside] == zones.NO_ZONE).all()


def test_a_shared_border_belongs_to_one_zone_only() -> None:
    store = GridStore(width_m=30.0, height_m=20.0, nx=4, ny=4)
    spec = store.spec()
    xs, ys = (g.ravel() for g in np.meshgrid(np.arange(0.0, 30.0, 2.5), np.arange(0.0, 20.0, 2.5)))
    hits = np.stack([zones.points_in_polygon(xs, ys, z.polygon) for z in spec.zones])
    assert (hits.sum(axis=0) == 1).all()


def test_the_analytics_grid_store_fast_path_agrees(spec: StoreSpec) -> None:
    """``GridStore.zone_of`` (synthetic analytics data) is a shortcut of the same rule."""
    store = GridStore()
    rng = np.random.default_rng(2)
    x = rng.uniform(0, store.width_m - 1e-3, 10_000)
    y = rng.uniform(0, store.height_m - 1e-3, 10_000)
    x[:2000] = rng.integers(0, store.nx, 2000) * (store.width_m / store.nx)
    y[1000:3000] = rng.integers(0, store.ny, 2000) * (store.height_m / store.ny)
    np.testing.assert_array_equal(store.zone_of(x, y), zones.zone_of(store.spec(), x, y))
