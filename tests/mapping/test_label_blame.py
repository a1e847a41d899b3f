"""The label-blame tool names the labels near the stretch a session lost, and only those."""

from __future__ import annotations

import numpy as np
import pandas as pd

from worker.sweeps.label_blame import blame, stretches


def test_stretches_join_lost_frames_at_most_the_gap_apart() -> None:
    t = np.arange(10) / 2.0
    lost = np.array([0, 1, 1, 0, 0, 0, 0, 1, 0, 1], bool)
    assert stretches(lost, t, gap_s=0.6) == [(1, 2), (7, 7), (9, 9)]
    assert stretches(lost, t, gap_s=2.0) == [(1, 2), (7, 9)]
    assert stretches(lost, t, gap_s=2.5) == [(1, 9)]


def _frames(xy: list[tuple[float, float]], zones: list[int]) -> pd.DataFrame:
    n = len(xy)
    return pd.DataFrame(
        {"run_id": ["train-00"] * n, "frame_in_run": np.arange(n) * 3, "t": np.arange(n) * 0.3,
         "x": [p[0] for p in xy], "y": [p[1] for p in xy], "u": np.ones(n), "v": np.zeros(n),
         "zone_id": zones}
    )  # fmt: skip


def test_a_lost_stretch_lists_the_mislabelled_views_of_its_place() -> None:
    # a session drives east along y = 2 through zone 0 (x < 5) into zone 1; the onboarded model
    # puts frames 4-6 (true x 4.5-5.5) in the wrong zone, the exact-pose one gets them right
    t = np.arange(12) * 0.5
    gx = 3.0 + 0.5 * np.arange(12)
    gt = pd.DataFrame({"t": t, "x": gx, "y": 2.0, "u": 1.0, "v": 0.0,
                       "zone_id": np.where(gx < 5.0, 0, 1)})  # fmt: skip
    pred_exact = {"t": t, "x": gx, "y": np.full(12, 2.0), "zone_id": gt["zone_id"].to_numpy()}
    onb_zone = gt["zone_id"].to_numpy().copy()
    onb_zone[[4, 5, 6]] = 1 - onb_zone[[4, 5, 6]]
    pred_onb = {**pred_exact, "zone_id": onb_zone}
    # labels: one view near x = 5 labelled a metre short (wrong zone), one right, one far away
    exact = _frames([(5.2, 2.0), (4.8, 2.0), (20.0, 2.0)], [1, 0, 3])
    labels = _frames([(4.2, 2.0), (4.8, 2.0), (21.5, 2.0)], [0, 0, 3])
    doc = {"pieces": [{"id": "train-00.1", "run_id": "train-00", "frames": [0, 2],
                       "placement": {"R": [[1, 0], [0, 1]], "t": [0, 0]}}]}  # fmt: skip
    res = blame(labels, exact, gt, pred_onb, pred_exact, doc,
                radius=1.0, heading_deg=45.0, gap_s=1.0, worst=5)  # fmt: skip
    assert res["lost_frames"] == 3 and res["won_frames"] == 0
    (s,) = res["stretches"]
    assert (s["start_s"], s["end_s"]) == (2.0, 3.0)
    assert s["labels_near"] == 2  # the far label (1.5 m off) is not near this place
    assert s["labels_near_over_0_3_m"] == 1 and s["labels_near_zone_wrong"] == 1
    worst = s["worst_labels"][0]
    assert worst["err_m"] == 1.0 and worst["zone"] == 0 and worst["zone_true"] == 1
    assert worst["piece"] == "train-00.1"  # frame 0 lies in the piece's keyframes
    assert s["worst_labels"][1]["piece"] == "bridged"  # frame 3: after the piece's last keyframe
