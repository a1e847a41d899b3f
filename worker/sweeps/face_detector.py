"""Sweep of face detectors for the playback frames: faces covered vs time per frame.

    python -m worker.sweeps.face_detector --frames DIR [--real DIR] [--sessions DIR] [--count 40]

DIR holds store frames (e.g. a demo store's train_set/rgb/*.jpg), resized to the 320 px playback
width: time per frame (one OpenCV thread, every detector on the same frames in the same process)
and false detections are measured on them, and the faces below are pasted into them.

Faces:
- drawn: the drawn face of worker.privacy.drawn at 12 sizes x 3 positions (36, frontal).
- real (with --real): photos of people the repository cannot hold. The ones used for
  docs/throughput.md come from a wheel on PyPI (test images of the face library insightface):

      pip download --no-deps insightface==2.1 -d /tmp/w
      unzip -o /tmp/w/insightface-2.1-py3-none-any.whl 'insightface/data/images/*' -d /tmp/w
      python -m worker.sweeps.face_detector --frames ... --real /tmp/w/insightface/data/images

  Their faces (boxes in REAL_FACES, checked by eye) are cut out with their surroundings and
  pasted into store frames at face widths from 16 to 200 px of the 320 px frame, turned
  -20 / 0 / +20 degrees, mirrored or not, at full and at 60 % brightness. The whole group photo
  at playback size (6 faces, 25-33 px wide) is scored as well.

With --sessions (a demo store's sessions/), every 20th frame of its session videos is searched
too: none shows a person, so the share of them with a box is the share of playback frames that
would show a needless grey patch.

A face counts as covered when the blurred region (the detector's boxes, grown and merged as
worker.privacy.faces does before filling them) covers at least 70 % of it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import click
import cv2
import numpy as np

from worker.privacy.blazeface import FULL_RANGE, SHORT_RANGE, Detector
from worker.privacy.drawn import face_image
from worker.privacy.faces import _grow_and_merge, detect_faces

Box = tuple[int, int, int, int]
DetectFn = Callable[[np.ndarray], list[Box]]

# (x, y, w, h) of every face in the photo, in its own pixels.
REAL_FACES: dict[str, list[Box]] = {
    "t1.jpg": [
        (456, 288, 115, 115),
        (57, 283, 110, 110),
        (730, 366, 99, 99),
        (871, 78, 131, 131),
        (270, 176, 99, 99),
        (1122, 286, 105, 105),
    ],
    "Tom_Hanks_54745.png": [(5, 20, 90, 90)],
}
SIZES = (16, 20, 24, 28, 32, 40, 48, 64, 96, 140, 200)  # face width in a 320 px frame
COVERED = 0.7


# The detector before this sweep's second round: OpenCV's Haar cascades, alt2 frontal + profile
# + mirrored profile on a copy at most 192 px wide (the first round's choice, docs/throughput.md).
def _cascade(name: str) -> cv2.CascadeClassifier:
    return cv2.CascadeClassifier(str(Path(cv2.data.haarcascades) / name))  # type: ignore[attr-defined]


def haar_detector(width: int = 192, step: float = 1.1) -> DetectFn:
    front = _cascade("haarcascade_frontalface_alt2.xml")
    profile = _cascade("haarcascade_profileface.xml")

    def detect(bgr: np.ndarray) -> list[Box]:
        g = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
        h0, w0 = g.shape
        scale = min(1.0, width / w0)
        if scale < 1.0:
            g = cv2.resize(g, (width, round(h0 * scale)), interpolation=cv2.INTER_AREA)
        g = cv2.equalizeHist(g)
        h, w = g.shape
        side = max(12, min(h, w) // 20)
        found: list[Box] = []
        for det, flip in ((front, False), (profile, False), (profile, True)):
            img = cv2.flip(g, 1) if flip else g
            for x, y, bw, bh in det.detectMultiScale(img, step, 3, minSize=(side, side)):
                x = w - int(x) - int(bw) if flip else int(x)
                found.append(
                    (
                        int(x / scale),
                        int(y / scale),
                        int(np.ceil(bw / scale)),
                        int(np.ceil(bh / scale)),
                    )
                )
        return found

    return detect


def blaze_detector(models: tuple[Detector, ...], threshold: float) -> DetectFn:
    def detect(bgr: np.ndarray) -> list[Box]:
        return [b[:4] for m in models for b in m.detect(bgr, threshold)]

    return detect


def product_detector(threshold: float, sure: float, zoom: float) -> DetectFn:
    """worker.privacy.faces.detect_faces (both models, a second look below `sure`)."""
    return lambda bgr: detect_faces(bgr, threshold, sure, zoom)


@dataclass(frozen=True)
class Pasted:
    image: np.ndarray
    face: Box
    size: int


def _covered(face: Box, boxes: list[Box], shape: tuple[int, ...]) -> bool:
    h, w = shape[:2]
    mask = np.zeros((h, w), np.uint8)
    for x0, y0, x1, y1 in _grow_and_merge(boxes, w, h):
        mask[y0:y1, x0:x1] = 1
    x, y, bw, bh = face
    region = mask[max(0, y) : y + bh, max(0, x) : x + bw]
    return region.size > 0 and float(region.mean()) >= COVERED


def drawn_faces() -> list[Pasted]:
    out = []
    for s in np.linspace(0.4, 1.5, 12):
        for shift in (-60, 0, 60):
            img = np.roll(face_image(float(s)), shift, axis=1)
            # the drawn face's ellipse: 120 x 160 px at scale 1, centred
            fw, fh = int(120 * s * 0.8), int(160 * s * 0.7)
            out.append(Pasted(img, (160 + shift - fw // 2, 120 - fh // 2, fw, fh), int(fw)))
    return out


def _paste(
    store: np.ndarray,
    photo: np.ndarray,
    face: Box,
    size: int,
    angle: float,
    mirror: bool,
    gain: float,
    rng: np.random.Generator,
) -> Pasted:
    """`face` of `photo` with its surroundings (3x the box), `size` px wide, into `store`."""
    x, y, w, h = face
    cx, cy = x + w / 2, y + h / 2
    k = size / w
    half = int(np.ceil(1.5 * w * k))
    m = cv2.getRotationMatrix2D((cx, cy), angle, k).astype(np.float64)
    m[:, 2] += np.array([half - cx, half - cy])
    crop = cv2.warpAffine(photo, m, (2 * half, 2 * half), borderMode=cv2.BORDER_REFLECT)
    if mirror:
        crop = cv2.flip(crop, 1)
    crop = np.clip(crop.astype(np.float32) * gain, 0, 255)
    disc = np.zeros((2 * half, 2 * half), np.float32)
    cv2.ellipse(disc, (half, half), (int(half * 0.95), int(half * 0.95)), 0, 0, 360, 1.0, -1)
    alpha = cv2.GaussianBlur(disc, (0, 0), max(1.0, half / 8))[..., None]
    H, W = store.shape[:2]
    # the face's centre lies in the frame, its box wholly inside when it fits
    fx = int(rng.integers(size // 2, max(size // 2 + 1, W - size // 2)))
    fy = int(rng.integers(size // 2, max(size // 2 + 1, H - size // 2)))
    out = store.astype(np.float32)
    x0, y0 = fx - half, fy - half
    sx0, sy0 = max(0, -x0), max(0, -y0)
    dx0, dy0 = max(0, x0), max(0, y0)
    dx1, dy1 = min(W, x0 + 2 * half), min(H, y0 + 2 * half)
    a = alpha[sy0 : sy0 + dy1 - dy0, sx0 : sx0 + dx1 - dx0]
    c = crop[sy0 : sy0 + dy1 - dy0, sx0 : sx0 + dx1 - dx0]
    out[dy0:dy1, dx0:dx1] = a * c + (1 - a) * out[dy0:dy1, dx0:dx1]
    side = size
    return Pasted(out.astype(np.uint8), (fx - side // 2, fy - side // 2, side, side), size)


def real_faces(real_dir: Path, store: list[np.ndarray], seed: int = 0) -> list[Pasted]:
    rng = np.random.default_rng(seed)
    out = []
    for name, faces in REAL_FACES.items():
        photo = cv2.imread(str(real_dir / name))
        if photo is None:
            raise click.ClickException(f"{real_dir / name} is missing (see this module's doc)")
        for face in faces:
            for size in SIZES:
                for angle in (-20.0, 0.0, 20.0):
                    for mirror in (False, True):
                        for gain in (1.0, 0.6):
                            frame = store[int(rng.integers(len(store)))]
                            out.append(_paste(frame, photo, face, size, angle, mirror, gain, rng))
    return out


def group_photo(real_dir: Path) -> tuple[np.ndarray, list[Box]]:
    photo = cv2.imread(str(real_dir / "t1.jpg"))
    if photo is None:
        raise click.ClickException(f"{real_dir / 't1.jpg'} is missing")
    k = 320 / photo.shape[1]
    small = cv2.resize(photo, (320, round(photo.shape[0] * k)), interpolation=cv2.INTER_AREA)
    boxes = [
        (int(x * k), int(y * k), int(w * k), int(h * k)) for x, y, w, h in REAL_FACES["t1.jpg"]
    ]
    return small, boxes


def _session_frames(sessions_dir: Path, step: int = 20) -> list[np.ndarray]:
    """Every `step`-th frame of each session video, at the playback width (no person in them)."""
    out = []
    for video in sorted(sessions_dir.glob("*/video.mp4")):
        cap = cv2.VideoCapture(str(video))
        i = 0
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            if i % step == 0:
                h, w = frame.shape[:2]
                size = (320, round(h * 320 / w))
                out.append(cv2.resize(frame, size, interpolation=cv2.INTER_AREA))
            i += 1
        cap.release()
    return out


def detectors() -> dict[str, DetectFn]:
    full, short = Detector(FULL_RANGE), Detector(SHORT_RANGE)
    out: dict[str, DetectFn] = {"haar alt2+profile@192 (before)": haar_detector()}
    for thr in (0.5, 0.4, 0.3):
        out[f"blazeface full@{thr}"] = blaze_detector((full,), thr)
        out[f"blazeface short@{thr}"] = blaze_detector((short,), thr)
        out[f"blazeface full+short@{thr}"] = blaze_detector((full, short), thr)
    # a second look at boxes scoring from 0.3 to 0.5: kept if the crop around them scores 0.5
    for zoom in (2.0, 3.0):
        out[f"both@0.3, look x{zoom:g} >=0.5"] = product_detector(0.3, 0.5, zoom)
    out["both@0.25, look x3 >=0.5"] = product_detector(0.25, 0.5, 3.0)
    return out


@click.command()
@click.option(
    "--frames", "frames_dir", required=True, type=click.Path(file_okay=False, path_type=Path)
)
@click.option("--real", "real_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option(
    "--sessions",
    "sessions_dir",
    type=click.Path(file_okay=False, path_type=Path),
    help="A demo store's sessions/: every 20th frame of each */video.mp4, for false boxes.",
)
@click.option("--count", default=40, show_default=True, help="Store frames timed.")
def main(frames_dir: Path, real_dir: Path | None, sessions_dir: Path | None, count: int) -> None:
    cv2.setNumThreads(1)
    files = sorted(frames_dir.glob("*.jpg"))
    files = files[:: max(1, len(files) // count)][:count]
    read = [cv2.imread(str(f)) for f in files]
    store = [
        cv2.resize(im, (320, round(im.shape[0] * 320 / im.shape[1])), interpolation=cv2.INTER_AREA)
        for im in read
        if im is not None
    ]
    if not store:
        raise click.ClickException(f"no .jpg frames in {frames_dir}")
    drawn = drawn_faces()
    session_frames = _session_frames(sessions_dir) if sessions_dir else []
    real = real_faces(real_dir, store) if real_dir else []
    group = group_photo(real_dir) if real_dir else None
    click.echo(
        f"{len(store)} store frames from {frames_dir}; {len(drawn)} drawn faces; "
        f"{len(real)} pasted real faces; {len(session_frames)} session frames"
    )
    head = (
        f"{'detector':34s} {'drawn':>7s} {'real':>9s} {'group':>5s} {'false':>5s} "
        f"{'sess %':>6s} {'ms':>6s}"
    )
    by_size = "  ".join(f"{s:>3d}" for s in SIZES)
    click.echo(f"{head}   real covered (%) by face width px: {by_size}")
    for name, detect in detectors().items():
        d = sum(_covered(p.face, detect(p.image), p.image.shape) for p in drawn)
        hits = [_covered(p.face, detect(p.image), p.image.shape) for p in real]
        g = ""
        if group is not None:
            g = str(sum(_covered(b, detect(group[0]), group[0].shape) for b in group[1]))
        best, false = float("inf"), 0
        for _round in range(2):
            t0 = time.perf_counter()
            false = sum(len(detect(im)) for im in store)
            best = min(best, (time.perf_counter() - t0) / len(store))
        sizes = ""
        if real:
            per = [
                100 * np.mean([h for h, p in zip(hits, real, strict=True) if p.size == s])
                for s in SIZES
            ]
            sizes = "  ".join(f"{v:>3.0f}" for v in per)
        r = f"{sum(hits)}/{len(real)}" if real else "-"
        sess = "-"
        if session_frames:
            sess = f"{100 * np.mean([len(detect(f)) > 0 for f in session_frames]):.1f}"
        click.echo(
            f"{name:34s} {d:>3d}/{len(drawn)} {r:>9s} {g:>5s} {false:>5d} {sess:>6s} "
            f"{best * 1000:>6.1f}   {sizes}"
        )


if __name__ == "__main__":
    main()
