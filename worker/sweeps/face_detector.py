"""Sweep of the face detector's settings: drawn faces found vs time per playback frame.

    python -m worker.sweeps.face_detector --frames DIR [--count 40]

DIR holds store frames (e.g. a demo store's train_set/rgb/*.jpg): the time per frame and the
false detections are measured on them, one OpenCV thread, every setting on the same frames in
the same process. Faces found: the drawn face of worker.privacy.drawn at 12 sizes x 3 positions
in a 320x240 frame (36 faces; the smallest is 48 px wide). The drawn face is frontal, so the
profile cascade's share is its time only; its smallest detectable face is its 20 px window over
the working scale (printed).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import click
import cv2
import numpy as np

from worker.privacy.drawn import face_image


@dataclass(frozen=True)
class Setting:
    frontal: str  # cascade file in cv2.data.haarcascades
    frontal_width: int
    profile_width: int  # 0: no profile passes
    scale_step: float = 1.1  # detectMultiScale's scaleFactor, both cascades

    @property
    def name(self) -> str:
        f = self.frontal.replace("haarcascade_frontalface_", "").replace(".xml", "")
        return f"{f}@{self.frontal_width} + profile@{self.profile_width or '-'} x{self.scale_step}"


SETTINGS = (
    Setting("haarcascade_frontalface_default.xml", 256, 256),  # before this sweep
    Setting("haarcascade_frontalface_alt2.xml", 256, 256),
    Setting("haarcascade_frontalface_alt2.xml", 224, 224),
    Setting("haarcascade_frontalface_alt2.xml", 208, 208),
    Setting("haarcascade_frontalface_alt2.xml", 192, 192),
    Setting("haarcascade_frontalface_alt2.xml", 192, 224),
    Setting("haarcascade_frontalface_default.xml", 192, 192),
    Setting("haarcascade_frontalface_alt2.xml", 192, 192, 1.15),
    Setting("haarcascade_frontalface_alt2.xml", 192, 192, 1.2),
    Setting("haarcascade_frontalface_alt2.xml", 256, 256, 1.2),
    Setting("haarcascade_frontalface_alt2.xml", 224, 224, 1.2),
    Setting("haarcascade_frontalface_alt2.xml", 176, 176),
    Setting("haarcascade_frontalface_alt2.xml", 160, 160),
)


def _cascade(name: str) -> cv2.CascadeClassifier:
    return cv2.CascadeClassifier(str(Path(cv2.data.haarcascades) / name))  # type: ignore[attr-defined]


def _gray(bgr: np.ndarray, width: int) -> np.ndarray:
    g = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    h0, w0 = g.shape
    if w0 > width:
        g = cv2.resize(g, (width, round(h0 * width / w0)), interpolation=cv2.INTER_AREA)
    return cv2.equalizeHist(g)


def _detect(det: cv2.CascadeClassifier, gray: np.ndarray, step: float, flip: bool = False) -> int:
    h, w = gray.shape
    side = max(12, min(h, w) // 20)
    img = cv2.flip(gray, 1) if flip else gray
    return len(det.detectMultiScale(img, scaleFactor=step, minNeighbors=3, minSize=(side, side)))


def drawn_faces() -> list[np.ndarray]:
    return [
        np.roll(face_image(float(s)), shift, axis=1)
        for s in np.linspace(0.4, 1.5, 12)
        for shift in (-60, 0, 60)
    ]


@click.command()
@click.option("--frames", "frames_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--count", default=40, show_default=True, help="Store frames timed.")
def main(frames_dir: Path, count: int) -> None:
    cv2.setNumThreads(1)
    files = sorted(frames_dir.glob("*.jpg"))
    files = files[:: max(1, len(files) // count)][:count]
    read = [cv2.imread(str(f)) for f in files]
    store = [
        cv2.resize(im, (320, round(im.shape[0] * 320 / im.shape[1])))
        for im in read
        if im is not None
    ]
    faces = drawn_faces()
    profile = _cascade("haarcascade_profileface.xml")
    click.echo(f"{len(store)} store frames from {frames_dir}, {len(faces)} drawn faces")
    click.echo(
        f"{'setting':46s} {'drawn found':>11s} {'false on store':>14s} {'ms/frame':>9s} "
        f"{'min profile px':>14s}"
    )
    for st in SETTINGS:
        front = _cascade(st.frontal)
        found = sum(_detect(front, _gray(f, st.frontal_width), st.scale_step) > 0 for f in faces)
        best = float("inf")
        false = 0
        for _round in range(2):
            t0 = time.perf_counter()
            false = 0
            for im in store:
                false += _detect(front, _gray(im, st.frontal_width), st.scale_step)
                if st.profile_width:
                    g = _gray(im, st.profile_width)
                    false += _detect(profile, g, st.scale_step)
                    false += _detect(profile, g, st.scale_step, flip=True)
            best = min(best, (time.perf_counter() - t0) / len(store))
        min_prof = 20 * 320 / st.profile_width if st.profile_width else float("nan")
        click.echo(
            f"{st.name:46s} {found:>8d}/{len(faces)} {false:>14d} {best * 1000:>9.1f} "
            f"{min_prof:>14.0f}"
        )


if __name__ == "__main__":
    main()
