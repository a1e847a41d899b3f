"""The admin's drag / turn / mirror of a mapping piece composes with its placement like plane
similarity transforms do: two nudges equal their composed transform, a mirror twice and four
quarter turns are the identity, and the piece turns about its path centroid."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from backend.domain.placement import Nudge, nudge_piece, placement_matrix


def _doc(R: list[list[float]], t: list[float], **extra: Any) -> dict[str, Any]:
    rng = np.random.default_rng(4)
    xy = np.cumsum(rng.normal(0.0, 0.3, (25, 2)), axis=0)
    uv = rng.normal(size=(25, 2))
    uv /= np.linalg.norm(uv, axis=1, keepdims=True)
    piece = {
        "id": "run.0",
        "run_id": "run",
        "frames": list(range(0, 100, 4)),
        "xy": xy.tolist(),
        "uv": uv.tolist(),
        "scale": 1.0,
        "status": "needs points",
        "candidate": {"R": R, "t": t, "method": "search", "cost": 0.3, "scan_m": 0.4},
        "placement": None,
        **extra,
    }
    return {"version": 1, "pieces": [piece]}


def _rot(deg: float) -> list[list[float]]:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return [[c, -s], [s, c]]


def _path(d: dict[str, Any]) -> np.ndarray:
    pl = d["placement"]
    return np.asarray(d["xy"]) @ np.asarray(pl["R"]).T + np.asarray(pl["t"])


def test_two_nudges_equal_their_composed_transform() -> None:
    doc = _doc(_rot(30), [4.0, 2.0])
    d = doc["pieces"][0]
    before = np.asarray(d["xy"]) @ np.asarray(_rot(30)).T + [4.0, 2.0]
    a = Nudge(dx=0.7, dy=-0.2, rotate_deg=35.0, mirror=True)
    b = Nudge(dx=-1.1, dy=0.4, rotate_deg=-80.0)
    nudge_piece(doc, "run.0", a)
    mid = _path(d)
    nudge_piece(doc, "run.0", b)
    after = _path(d)
    # the same two plane maps (each about the path's centroid at its time) applied as a product
    Ma = a.matrix(before.mean(0))
    Mb = b.matrix(mid.mean(0))
    composed = np.c_[before, np.ones(len(before))] @ (Mb @ Ma).T
    np.testing.assert_allclose(after, composed[:, :2], atol=1e-9)
    np.testing.assert_allclose(
        placement_matrix(d["placement"]), Mb @ Ma @ placement_matrix(d["candidate"]), atol=1e-9
    )
    # a nudge turns about the centroid (which then moves by the shift only)
    np.testing.assert_allclose(mid.mean(0), before.mean(0) + np.array([0.7, -0.2]), atol=1e-9)
    assert d["status"] == "placed" and d["placement"]["method"] == "moved"
    # the worker's search scores belonged to its pose: cleared, not carried over
    assert d["placement"]["cost"] is None and d["placement"]["scan_m"] is None


def test_mirror_twice_and_four_quarter_turns_are_the_identity() -> None:
    doc = _doc(_rot(-50), [1.0, 6.0])
    d = doc["pieces"][0]
    nudge_piece(doc, "run.0", Nudge(rotate_deg=0.0))
    start = _path(d)
    nudge_piece(doc, "run.0", Nudge(mirror=True))
    mirrored = _path(d)
    assert np.abs(mirrored - start).max() > 0.1
    assert np.linalg.det(np.asarray(d["placement"]["R"])) == pytest.approx(-1.0)
    # a mirror about the vertical through the centroid: y unchanged, x reflected
    c = start.mean(0)
    np.testing.assert_allclose(mirrored[:, 1], start[:, 1], atol=1e-9)
    np.testing.assert_allclose(mirrored[:, 0], 2 * c[0] - start[:, 0], atol=1e-9)
    nudge_piece(doc, "run.0", Nudge(mirror=True))
    np.testing.assert_allclose(_path(d), start, atol=1e-9)
    for _ in range(4):
        nudge_piece(doc, "run.0", Nudge(rotate_deg=90.0))
    np.testing.assert_allclose(_path(d), start, atol=1e-9)
    nudge_piece(doc, "run.0", Nudge(dx=2.0, dy=-1.0, rotate_deg=5.0))
    assert np.abs(_path(d) - start).max() > 1.0


def test_a_nudge_of_a_piece_placed_by_points_reports_its_new_residual() -> None:
    doc = _doc(_rot(0), [0.0, 0.0])
    d = doc["pieces"][0]
    xy = np.asarray(d["xy"])
    pts = [[0, *xy[0]], [96, *xy[-1]]]
    d["placement"] = {"R": _rot(0), "t": [0.0, 0.0], "method": "points", "points": pts}
    nudge_piece(doc, "run.0", Nudge(dx=0.5))
    assert d["placement"]["residual_m"] == pytest.approx(0.5)
    assert d["placement"]["points"] == pts
    nudge_piece(doc, "run.0", Nudge(dx=-0.5))
    assert d["placement"]["residual_m"] == pytest.approx(0.0, abs=1e-9)


def test_a_piece_with_no_position_cannot_be_nudged() -> None:
    doc = _doc(_rot(0), [0.0, 0.0])
    doc["pieces"][0]["candidate"] = None
    with pytest.raises(ValueError, match="two points"):
        nudge_piece(doc, "run.0", Nudge(dx=1.0))
    with pytest.raises(KeyError):
        nudge_piece(doc, "run.9", Nudge(dx=1.0))


def test_a_cameras_heading_is_compared_with_where_its_path_goes() -> None:
    """A cart rolls where its camera looks: along a bend the angle between heading and travel is
    near zero in whatever frame the path is drawn (turned, shifted, scaled), a path whose camera
    looks 57 deg away from where it goes says 57, and a stop says nothing."""
    from backend.domain.placement import heading_vs_travel_deg

    s = np.linspace(0.0, 6.0, 41)  # 0.15 m apart: 2 m straight, then a bend of radius 4 m
    ang = np.where(s < 2.0, 0.0, (s - 2.0) / 4.0)
    xy = np.zeros((len(s), 2))
    for i in range(1, len(s)):
        a = ang[i - 1]
        xy[i] = xy[i - 1] + 0.15 * np.array([np.cos(a), np.sin(a)])
    uv = np.c_[np.cos(ang), np.sin(ang)]
    off = heading_vs_travel_deg(xy, uv)
    assert np.isnan(off[0]) and np.isnan(off[-1])
    assert np.nanmax(off) < 5.0, np.nanmax(off)
    th = 2.0
    R = 3.0 * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    turned = heading_vs_travel_deg(xy @ R.T + 7.0, uv @ (R / 3.0).T, chord_m=1.2)
    assert np.nanmax(turned) < 5.0
    a = np.radians(57.0)
    away = uv @ np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]).T
    assert abs(float(np.nanmedian(heading_vs_travel_deg(xy, away))) - 57.0) < 3.0
    still = heading_vs_travel_deg(np.zeros((10, 2)), np.tile([1.0, 0.0], (10, 1)))
    assert np.isnan(still).all()


def test_keyframes_whose_path_runs_against_the_camera_label_nothing() -> None:
    """SfM's last keyframes of a piece up an aisle run a metre back down it while the camera
    still looks up the aisle (seen on make demo's store). Those keyframes label nothing: the
    frames there are bridged from the keyframes before to the next piece, where the cart really
    was. A piece that stands still keeps its keyframes."""
    from backend.domain.labels import frame_poses, trusted_keyframes

    f = np.arange(0, 100, 4)  # 25 keyframes, 0.4 s apart at 10 fps, 0.2 m apart: 0.5 m/s
    y = 0.2 * np.arange(len(f))
    y[-4:] = y[-5] - 0.25 * np.arange(1, 5)  # the tail runs back 1 m
    up = np.tile([0.0, 1.0], (len(f), 1))
    a = {"xy": np.c_[np.zeros(len(f)), y], "uv": up}
    keep = trusted_keyframes(a["xy"], a["uv"])
    assert keep[:19].all() and not keep[-4:].any(), keep
    f2 = np.arange(104, 160, 4)
    b_y = 0.2 * np.arange(len(f2)) + 0.05 * 104
    eye = [[1.0, 0.0], [0.0, 1.0]]

    def piece(pid: str, frames: np.ndarray, xy: np.ndarray) -> dict[str, Any]:
        return {
            "id": pid, "run_id": "r", "frames": frames.tolist(), "xy": xy.tolist(),
            "uv": np.tile([0.0, 1.0], (len(frames), 1)).tolist(), "scale": 1.0,
            "placement": {"R": eye, "t": [0.0, 0.0]},
        }  # fmt: skip

    doc = {
        "runs": [{"run_id": "r", "fps": 10.0, "n_frames": 160}],
        "pieces": [piece("r.0", f, a["xy"]), piece("r.1", f2, np.c_[np.zeros(len(f2)), b_y])],
    }
    fp = frame_poses(doc, "r")
    truth_y = 0.05 * np.arange(157)  # where the cart was, up to the last keyframe
    assert fp["valid"][:157].all()
    err = np.abs(fp["y"][:157] - truth_y)
    assert err.max() < 0.05, err.max()
    still = np.zeros((10, 2))
    assert trusted_keyframes(still, np.tile([0.0, 1.0], (10, 1))).all()


def test_the_spans_left_out_are_the_runs_of_the_mask() -> None:
    """The runs of keyframes the map job reports as not reconstructed (and the labels as
    untrusted): first and last index of each, none for an empty or all-false mask."""
    from backend.domain.placement import true_runs

    m = np.array([1, 1, 0, 0, 1, 0, 1, 1, 1], bool)
    assert true_runs(m) == [(0, 1), (4, 4), (6, 8)]
    assert true_runs(~m) == [(2, 3), (5, 5)]
    assert true_runs(np.zeros(4, bool)) == [] and true_runs(np.zeros(0, bool)) == []
    assert true_runs(np.ones(3, bool)) == [(0, 2)]
