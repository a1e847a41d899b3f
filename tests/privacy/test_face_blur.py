"""Faces are blurred in every frame the product shows."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.support.faces import face_image
from worker.privacy.faces import blur_faces, detect_faces
from worker.video.thumbnails import write_session_frames


def test_a_detected_face_is_unrecognisable_after_blurring() -> None:
    img = face_image(1.0)
    boxes = detect_faces(img)
    assert len(boxes) >= 1
    out, n = blur_faces(img)
    assert n == len(boxes)
    assert detect_faces(out) == []
    x, y, w, h = boxes[0]
    before = img[y : y + h, x : x + w].reshape(-1, 3).astype(float).std(axis=0).mean()
    after = out[y : y + h, x : x + w].reshape(-1, 3).astype(float).std(axis=0).mean()
    assert after < before / 3
    assert np.array_equal(out[:10, :10], img[:10, :10]), "the rest of the frame is untouched"


def test_playback_frames_of_a_video_have_no_detectable_face(tmp_path: Path) -> None:
    video = tmp_path / "shopper.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"mp4v"), 10, (320, 240))
    for i in range(20):
        writer.write(np.roll(face_image(0.8 + 0.02 * i), i * 2, axis=1))
    writer.release()
    stats = write_session_frames(video, tmp_path / "frames" / "s1", sample_fps=3.0)
    index = json.loads((tmp_path / "frames" / "s1" / "index.json").read_text())
    assert stats["frames"] == len(index) == 6
    assert stats["faces_blurred"] >= 6
    for entry in index:
        jpg = cv2.imread(str(tmp_path / "frames" / "s1" / f"{entry['frame_index']:07d}.jpg"))
        assert jpg is not None and jpg.shape == (240, 320, 3)
        assert detect_faces(jpg) == [], entry
    assert not (tmp_path / "frames" / "s1.tmp").exists()


@pytest.mark.parametrize("size", [(1280, 720), (1920, 1080)])
def test_faces_in_hd_frames_are_found_at_the_working_resolution(size: tuple[int, int]) -> None:
    """Cart cameras record 720p and 1080p: the detector works on a bounded copy, boxes scale up."""
    img = face_image(size[1] / 240 * 0.9, size)  # a face about 60 % of the frame high
    boxes = detect_faces(img)
    assert len(boxes) >= 1
    x, y, w, h = boxes[0]
    cx, cy = size[0] // 2, size[1] // 2
    assert x < cx < x + w and y < cy < y + h, "the box is where the face is, in frame pixels"
    assert w > size[0] / 8, "the box is scaled back to the frame, not left at working size"
    out, n = blur_faces(img)
    assert n == len(boxes) and detect_faces(out) == []
    small = cv2.resize(out, (320, round(320 * size[1] / size[0])), interpolation=cv2.INTER_AREA)
    assert detect_faces(small) == [], "nor on the playback-sized copy"


@pytest.mark.parametrize("angle", [-30, 0, 30])
@pytest.mark.parametrize("scale", [0.2, 0.5, 1.2])
def test_small_near_and_tilted_faces_are_blurred(scale: float, angle: int) -> None:
    """A shopper's face 24 px wide in a playback frame, or filling it, or a tilted head: each is
    covered (the Haar cascades used before missed faces under 33 px and tilted ones)."""
    img = face_image(scale)
    rot = cv2.getRotationMatrix2D((160, 120), angle, 1.0)
    img = cv2.warpAffine(img, rot, (320, 240), borderMode=cv2.BORDER_REPLICATE)
    out, n = blur_faces(img)
    assert n >= 1
    # the drawn face's eyes and mouth (the centre of the ellipse) are filled with one colour
    half = max(4, int(25 * scale))
    centre = out[120 - half : 120 + half, 160 - half : 160 + half].reshape(-1, 3).astype(float)
    assert centre.std(axis=0).max() < 1.0
    assert detect_faces(out) == []


def test_a_frame_without_a_face_is_left_alone() -> None:
    img = np.full((240, 320, 3), (90, 110, 130), np.uint8)
    cv2.rectangle(img, (40, 40), (280, 200), (30, 60, 160), -1)  # a shelf-coloured block
    out, n = blur_faces(img)
    assert n == 0 and np.array_equal(out, img)


def test_thumbnail_threads_starting_at_once_load_the_face_models_one_at_a_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """OpenCV's TFLite importer fills its operator table on first use without a lock; a CI run
    once saw a worker's second thread fail to load BlazeFace meanwhile ("Unsupported operator
    type RELU") and the job take a retry. Six threads that each need their own network, started
    together, never load two at once, and every one of them gets a working detector."""
    import threading
    import time

    from worker.privacy.blazeface import FULL_RANGE, Detector

    real = cv2.dnn.readNetFromTFLite
    inside, most = 0, 0
    count = threading.Lock()

    def slow_load(path: str) -> cv2.dnn.Net:
        nonlocal inside, most
        with count:
            inside += 1
            most = max(most, inside)
        time.sleep(0.05)  # wide enough for the others to arrive
        try:
            return real(path)
        finally:
            with count:
                inside -= 1

    monkeypatch.setattr(cv2.dnn, "readNetFromTFLite", slow_load)
    det = Detector(FULL_RANGE)
    start = threading.Barrier(6)
    scores: list[float] = []

    def one() -> None:
        start.wait()
        scores.append(float(det.scores_and_boxes(np.zeros((120, 160, 3), np.uint8))[0].max()))

    threads = [threading.Thread(target=one) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert most == 1, f"{most} models were loaded at once"
    assert len(scores) == 6 and all(0.0 <= s <= 1.0 for s in scores), scores
