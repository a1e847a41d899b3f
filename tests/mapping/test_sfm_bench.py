"""`egocart bench sfm`'s parts: settings named on the command line reach pycolmap's options and
the keyframe rule, unknown keys are refused with the known ones, a piece is scored after the best
rigid fit (no scale, no mirror), and keyframes can be taken from the start of a video only."""

from __future__ import annotations

from pathlib import Path

import click
import cv2
import numpy as np
import pytest

from worker.mapping.keyframes import KEYFRAMES, select_keyframes
from worker.mapping.reconstruct import SFM
from worker.mapping.sfm_bench import parse_setting, rigid_errors


def test_a_setting_changes_only_what_it_names() -> None:
    name, sfm, rule = parse_setting("lean:max_features=2048,quadratic=false,max_gap=6")
    assert name == "lean"
    assert (sfm.max_features, sfm.quadratic, rule.max_gap) == (2048, False, 6)
    assert (sfm.overlap, sfm.first_octave, rule.min_flow_px) == (
        SFM.overlap,
        SFM.first_octave,
        KEYFRAMES.min_flow_px,
    )
    with pytest.raises(click.BadParameter, match=r"unknown key 'octaves'.*max_features"):
        parse_setting("x:octaves=3")
    with pytest.raises(click.BadParameter, match="name:key=value"):
        parse_setting("max_features=2048")


def test_rigid_error_ignores_where_a_piece_lies_but_not_its_scale_or_a_mirror() -> None:
    rng = np.random.default_rng(0)
    truth = rng.uniform(0, 10, (40, 2))
    th = 1.1
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    own = (truth - 3.0) @ R.T + 7.0  # the same path in a frame of its own
    assert rigid_errors(own, truth).max() < 1e-9
    assert rigid_errors(own * 1.1, truth).mean() > 0.1  # 10 % scale error shows
    assert rigid_errors(own * np.array([1.0, -1.0]), truth).mean() > 0.5  # a mirror shows


def test_keyframes_from_the_first_frames_only(tmp_path: Path) -> None:
    video = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (160, 120))
    rng = np.random.default_rng(1)
    base = rng.integers(0, 255, (120, 400, 3), dtype=np.uint8)
    base = cv2.GaussianBlur(base, (5, 5), 0)
    for i in range(60):  # the view slides 4 px a frame
        w.write(np.ascontiguousarray(base[:, 4 * i : 4 * i + 160]))
    w.release()
    whole = select_keyframes(video, tmp_path / "all", "v")
    first = select_keyframes(video, tmp_path / "first", "v", max_frames=20)
    assert whole.n_frames == 60 and first.n_frames == 20
    assert first.indices == [i for i in whole.indices if i < 20]
    assert len(first.indices) >= 5  # 4 px a frame: a keyframe every 3 frames or so


def test_keyframes_decoded_ahead_are_those_decoded_in_turns(tmp_path: Path) -> None:
    """Decoding on a thread ahead of the optical flow picks the same keyframes, dark stretch
    included, as decoding and flow in turns."""
    video = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (160, 120))
    rng = np.random.default_rng(2)
    base = cv2.GaussianBlur(rng.integers(0, 255, (120, 600, 3), dtype=np.uint8), (5, 5), 0)
    for i in range(100):
        frame = np.ascontiguousarray(base[:, 4 * i : 4 * i + 160])
        w.write(frame // 20 if 40 <= i < 50 else frame)  # a dark stretch
    w.release()
    ahead = select_keyframes(video, tmp_path / "ahead", "v")
    turns = select_keyframes(video, tmp_path / "turns", "v", decode_ahead=False)
    assert ahead.n_frames == turns.n_frames == 100
    assert ahead.indices == turns.indices and len(ahead.indices) >= 10
    assert ahead.bad_spans == turns.bad_spans and ahead.bad_spans
