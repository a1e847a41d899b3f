"""Probe an untrusted video: magic bytes first, then OpenCV, then sanity limits."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2

from backend.videos.sniff import ALLOWED_CONTAINERS, describe_unknown, sniff_container

# FourCCs as OpenCV's FFmpeg backend reports them, for codecs this build decodes.
ALLOWED_CODECS = {
    "avc1": "h264",
    "h264": "h264",
    "H264": "h264",
    "mp4v": "mpeg4",
    "MP4V": "mpeg4",
    "FMP4": "mpeg4",
    "XVID": "mpeg4",
    "xvid": "mpeg4",
    "DIVX": "mpeg4",
    "MJPG": "mjpeg",
    "mjpg": "mjpeg",
    "VP80": "vp8",
    "vp08": "vp8",
    "VP90": "vp9",
    "vp09": "vp9",
}


# The shortest input worth localizing. The smoother needs a run of frames to tell a cart's path
# from noise (and to bridge a short unlocalized gap), and a clip of a second or two is no cart
# session: a one-frame video once became a "ready" session with a confident zone.
MIN_SECONDS = 2.5
MIN_SAMPLED_FRAMES = 6


class VideoRejected(ValueError):
    """The file is not a video this product can localize; the message says why."""


@dataclass(frozen=True)
class VideoInfo:
    container: str
    codec: str
    fps: float
    frame_count: int
    width: int
    height: int
    duration_s: float

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def _fourcc(cap: cv2.VideoCapture) -> str:
    code = int(cap.get(cv2.CAP_PROP_FOURCC))
    return "".join(chr((code >> (8 * i)) & 0xFF) for i in range(4)).strip("\x00")


def _has_video_track(path: Path, container: str, window: int = 4 * 1024 * 1024) -> bool | None:
    """Whether the container's headers declare a video track; None when they cannot tell."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(window)
        fh.seek(max(0, size - window))
        tail = fh.read(window) if size > window else b""
    if container == "avi":
        streams = [head[i + 8 : i + 12] for i in _find_all(head, b"strh")]
        return (b"vids" in streams) if streams else None
    if container in ("mp4", "mov"):
        blob = head + tail
        if b"moov" not in blob:
            return None  # the index is missing (truncated), so nothing is declared
        handlers = [blob[i + 12 : i + 16] for i in _find_all(blob, b"hdlr")]
        return (b"vide" in handlers) if handlers else None
    return None


def _find_all(data: bytes, tag: bytes) -> list[int]:
    out, i = [], data.find(tag)
    while i >= 0:
        out.append(i)
        i = data.find(tag, i + 1)
    return out


def _count_frames(cap: cv2.VideoCapture, limit: int) -> int:
    """Frames that actually decode (grab only), up to limit."""
    n = 0
    while n < limit and cap.grab():
        n += 1
    return n


def probe(
    path: Path,
    *,
    max_pixels: int = 3840 * 2160,
    max_seconds: float = 4 * 3600.0,
    min_seconds: float = MIN_SECONDS,
    sample_fps: float = 3.0,
    min_sampled_frames: int = MIN_SAMPLED_FRAMES,
) -> VideoInfo:
    """Describe a video, or raise VideoRejected with a reason a person understands.

    Besides format and size limits, a video must last at least `min_seconds` and give at least
    `min_sampled_frames` frames when sampled at `sample_fps` (what the localizer will see)."""
    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(64)
    container = sniff_container(head)
    if container is None or container not in ALLOWED_CONTAINERS:
        raise VideoRejected(f"not a supported video: {describe_unknown(head)}")
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    try:
        if not cap.isOpened():
            if _has_video_track(path, container) is False:
                raise VideoRejected("the file has no video stream")
            raise VideoRejected("the video could not be opened (damaged or truncated file?)")
        codec_tag = _fourcc(cap)
        width = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        height = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        if width <= 0 or height <= 0:
            raise VideoRejected("the file has no video stream")
        if width * height > max_pixels:
            raise VideoRejected(
                f"resolution {width}x{height} is larger than the limit of {max_pixels} pixels"
            )
        codec = ALLOWED_CODECS.get(codec_tag)
        if codec is None:
            raise VideoRejected(
                f"unsupported video codec {codec_tag!r}; use H.264, MPEG-4, MJPEG, VP8 or VP9"
            )
        if not (0.5 <= fps <= 240):
            raise VideoRejected(f"implausible frame rate {fps:.3g} fps")
        duration = count / fps if count > 0 else 0.0
        if duration > max_seconds:
            raise VideoRejected(
                f"the video claims {duration / 3600:.1f} h, longer than the limit of {max_seconds / 3600:.1f} h"
            )
        ok, frame = cap.read()
        if not ok or frame is None:
            raise VideoRejected("no frame could be decoded (damaged or truncated file?)")
        # The container's frame count can lie either way (a claimed 10 h, or none at all): a
        # video that claims to be short, or claims nothing, is counted by decoding (grab only,
        # at most the frames the minimum needs).
        need = max(math.ceil(min_seconds * fps), 1)
        seen, seen_s = count, duration
        if count < need:
            seen = 1 + _count_frames(cap, need - 1)
            seen_s = seen / fps
        sampled = math.floor(seen_s * sample_fps + 1e-9) + 1 if sample_fps > 0 else seen
        sampled = min(sampled, seen)
        if seen_s < min_seconds or sampled < min_sampled_frames:
            raise VideoRejected(
                f"the video is too short to localize: {seen} frame{'s' if seen != 1 else ''} "
                f"({seen_s:.1f} s, {sampled} sampled at {sample_fps:g} fps); a cart session "
                f"needs at least {min_seconds:g} s and {min_sampled_frames} sampled frames"
            )
    finally:
        cap.release()
    return VideoInfo(container, codec, fps, count, width, height, duration)
