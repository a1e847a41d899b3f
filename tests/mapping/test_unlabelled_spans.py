"""A placed piece whose path runs back against where its camera looks (a wrong path from
Structure from Motion, seen at a piece's end on `make demo`'s store): the store page lists that
stretch with its video time as placed but not labelled, and the count of frames an accept would
label leaves it out."""

from __future__ import annotations

import numpy as np
from fastapi.testclient import TestClient

from backend.core.settings import Settings
from tests.accounts.helpers import api, login
from tests.mapping.scenes import demo_store_with_mapped_video
from worker.sim.store import aisle_centre_x


def _doc(tail_back: bool) -> dict[str, object]:
    """30 keyframes up aisle 2 at 10 fps, 0.2 m apart, the camera looking up the aisle; with
    ``tail_back`` the last 5 run 1.25 m back down it."""
    y = np.linspace(5.6, 11.4, 30)
    if tail_back:
        y[25:] = y[24] - 0.25 * np.arange(1, 6)
    xy = np.c_[np.full(30, aisle_centre_x(2)), y]
    eye = [[1.0, 0.0], [0.0, 1.0]]
    pl = {"R": eye, "t": [0.0, 0.0], "method": "chain", "cost": 0.1}
    piece = {
        "id": "trip.0", "run_id": "trip", "frames": list(range(0, 120, 4)), "span_s": [0.0, 11.6],
        "xy": xy.tolist(), "uv": np.tile([[0.0, 1.0]], (30, 1)).tolist(), "scale": 1.0,
        "checks": {}, "candidate": pl, "placement": pl, "status": "placed",
    }  # fmt: skip
    run = {"run_id": "trip", "video": "trip.mp4", "fps": 10.0, "n_frames": 120, "width": 320,
           "height": 240, "keyframes": 30, "depth": True}  # fmt: skip
    return {"version": 1, "runs": [run], "pieces": [piece], "unplaced_spans": []}


def _mapping(settings: Settings, tail_back: bool) -> dict[str, object]:
    demo_store_with_mapped_video(settings, _doc(tail_back), "trip.mp4")
    with api(settings) as c:
        client: TestClient = c
        login(client, "admin")
        r = client.get("/api/stores/demo/mapping")
        assert r.status_code == 200, r.text
        return dict(r.json())


def test_the_store_page_lists_a_stretch_that_runs_against_its_camera(settings: Settings) -> None:
    m = _mapping(settings, tail_back=True)
    spans = m["unlabelled_spans"]
    assert isinstance(spans, list) and len(spans) == 1
    (sp,) = spans
    # keyframes 25-29 (frames 100-116): the stretch from 10.0 s to the end of the piece
    assert sp["run_id"] == "trip" and sp["piece"] == "trip.0"
    assert (sp["start_s"], sp["end_s"]) == (10.0, 11.7)
    assert "against the camera" in sp["reason"]
    # 3 fps up to the last kept keyframe (frame 96): frames 0, 3, ..., 96
    assert m["labelled_frames"] == 33


def test_a_right_path_has_no_such_stretch(settings: Settings) -> None:
    m = _mapping(settings, tail_back=False)
    assert m["unlabelled_spans"] == []
    assert m["labelled_frames"] == 39  # frames 0, 3, ..., 114 (the last keyframe is 116)


def _doc_with_gap(moved_m: float) -> dict[str, object]:
    """The right path of ``_doc``, then one keyframe more 6 s after the last (frame 176) and
    ``moved_m`` further up the aisle: SfM registered nothing in between."""
    doc = _doc(tail_back=False)
    (piece,) = doc["pieces"]  # type: ignore[attr-defined]
    last = piece["xy"][-1]
    piece["xy"].append([last[0], last[1] + moved_m])
    piece["uv"].append([0.0, 1.0])
    piece["frames"].append(176)
    piece["span_s"] = [0.0, 17.6]
    doc["runs"][0]["n_frames"] = 180  # type: ignore[index]
    return doc


def test_a_lone_keyframe_after_seconds_of_nothing_labels_nothing(settings: Settings) -> None:
    """On the seed-15 layout a tour's last keyframe came 6 s after the one before it and 8.9 m
    away (the cart went 2.7 m round a corner): the frames interpolated towards it were metres
    off. Such a break is not bridged, and the store page says where it is."""
    demo_store_with_mapped_video(settings, _doc_with_gap(3.0), "trip.mp4")
    with api(settings) as c:
        login(c, "admin")
        m = c.get("/api/stores/demo/mapping").json()
    (sp,) = m["unlabelled_spans"]
    assert (sp["start_s"], sp["end_s"]) == (11.6, 17.7) and "registered nothing" in sp["reason"]
    assert m["labelled_frames"] == 39  # as without the lone keyframe


def test_a_stop_inside_a_piece_is_still_labelled(settings: Settings) -> None:
    """The same 6 s without a keyframe where the cart stood still (shoppers stop): labelled."""
    demo_store_with_mapped_video(settings, _doc_with_gap(0.05), "trip.mp4")
    with api(settings) as c:
        login(c, "admin")
        m = c.get("/api/stores/demo/mapping").json()
    assert m["unlabelled_spans"] == []
    assert m["labelled_frames"] == 59  # frames 0, 3, ..., 174
