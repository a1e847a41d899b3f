"""A corpus of hostile uploads, generated at test time (OpenCV, byte surgery, zipfile)."""

from __future__ import annotations

import struct
import zipfile
from collections.abc import Callable
from pathlib import Path

from tests.support.videos import write_video


def _patch_all(data: bytearray, tag: bytes, offset: int, fmt: str, value: int) -> int:
    """Overwrite a field at `offset` after every occurrence of `tag`; returns how many."""
    n, start = 0, 0
    while (i := data.find(tag, start)) >= 0:
        struct.pack_into(fmt, data, i + offset, value)
        n, start = n + 1, i + len(tag)
    return n


def empty(d: Path) -> Path:
    p = d / "empty.mp4"
    p.write_bytes(b"")
    return p


def text_renamed(d: Path) -> Path:
    p = d / "notes.mp4"
    p.write_text("shopping list:\n- milk\n- bread\n" * 20)
    return p


def zip_bomb(d: Path, megabytes: int = 64) -> Path:
    """A ZIP of many megabytes of zeros (a few tens of kB on disk), renamed .mp4."""
    p = d / "bomb.mp4"
    block = bytes(1024 * 1024)
    with (
        zipfile.ZipFile(p, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as z,
        z.open("zeros.bin", "w", force_zip64=True) as fh,
    ):
        for _ in range(megabytes):
            fh.write(block)
    return p


def truncated_mp4(d: Path) -> Path:
    """A real MPEG-4 clip cut in half: the index (moov, written last) is gone."""
    full = write_video(d / "whole.mp4", frames=40)
    p = d / "truncated.mp4"
    data = full.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    full.unlink()
    return p


def _chunk(tag: bytes, payload: bytes) -> bytes:
    pad = b"\x00" if len(payload) % 2 else b""
    return tag + struct.pack("<I", len(payload)) + payload + pad


def _list(kind: bytes, *chunks: bytes) -> bytes:
    return _chunk(b"LIST", kind + b"".join(chunks))


def audio_only_avi(d: Path, seconds: float = 2.0) -> Path:
    """A valid AVI whose only stream is 8 kHz PCM audio: no video stream at all."""
    rate = 8000
    samples = bytes((i * 7) % 256 for i in range(int(rate * seconds)))
    avih = struct.pack("<14I", 0, rate, 0, 0x10, 0, 0, 1, rate, 0, 0, 0, 0, 0, 0)
    strh = (
        b"auds"
        + b"\x00" * 4
        + struct.pack(
            "<IHHIIIIIIIIhhhh", 0, 0, 0, 0, 1, rate, 0, len(samples), rate, 0, 1, 0, 0, 0, 0
        )
    )
    strf = struct.pack("<HHIIHHH", 1, 1, rate, rate, 1, 8, 0)
    movi = _list(b"movi", _chunk(b"00wb", samples))
    idx1 = _chunk(b"idx1", b"00wb" + struct.pack("<III", 0x10, 4, len(samples)))
    hdrl = _list(
        b"hdrl", _chunk(b"avih", avih), _list(b"strl", _chunk(b"strh", strh), _chunk(b"strf", strf))
    )
    body = b"AVI " + hdrl + movi + idx1
    p = d / "audio_only.avi"
    p.write_bytes(b"RIFF" + struct.pack("<I", len(body)) + body)
    return p


def absurd_resolution(d: Path, side: int = 16000) -> Path:
    """An MJPEG AVI whose headers and every JPEG frame claim side x side pixels."""
    src = write_video(d / "small.avi", frames=6, fourcc="MJPG", size=(64, 48))
    data = bytearray(src.read_bytes())
    src.unlink()
    # avih: dwWidth, dwHeight at payload offsets 32, 36; strf (BITMAPINFOHEADER): biWidth, biHeight at 4, 8.
    assert _patch_all(data, b"avih", 8 + 32, "<I", side) == 1
    assert _patch_all(data, b"avih", 8 + 36, "<I", side) == 1
    assert _patch_all(data, b"strf", 8 + 4, "<i", side) >= 1
    assert _patch_all(data, b"strf", 8 + 8, "<i", side) >= 1
    # JPEG SOF0 (FF C0): length(2) precision(1) height(2) width(2).
    assert _patch_all(data, b"\xff\xc0", 5, ">H", side) >= 6
    assert _patch_all(data, b"\xff\xc0", 7, ">H", side) >= 6
    p = d / "huge.avi"
    p.write_bytes(bytes(data))
    return p


def ten_hour_claim(d: Path, fps: float = 10.0) -> Path:
    """A short MJPEG AVI whose headers claim 10 hours of frames."""
    src = write_video(d / "short.avi", frames=10, fps=fps, fourcc="MJPG")
    data = bytearray(src.read_bytes())
    src.unlink()
    frames = int(10 * 3600 * fps)
    # avih dwTotalFrames at payload offset 16; video strh dwLength at payload offset 32.
    assert _patch_all(data, b"avih", 8 + 16, "<I", frames) == 1
    assert _patch_all(data, b"strh", 8 + 32, "<I", frames) >= 1
    p = d / "ten_hours.avi"
    p.write_bytes(bytes(data))
    return p


def ten_hour_mp4(d: Path) -> Path:
    """A short MPEG-4 clip whose mvhd, tkhd and mdhd durations claim 10 hours."""
    src = write_video(d / "short.mp4", frames=10, fps=10.0)
    data = bytearray(src.read_bytes())
    src.unlink()
    # Version-0 boxes, offsets from the type tag: mvhd/mdhd timescale +16, duration +20;
    # tkhd duration +24, in the movie (mvhd) timescale.
    mvhd, mdhd, tkhd = data.find(b"mvhd"), data.find(b"mdhd"), data.find(b"tkhd")
    assert min(mvhd, mdhd, tkhd) >= 0 and data[mvhd + 4] == data[mdhd + 4] == data[tkhd + 4] == 0
    movie_scale = struct.unpack_from(">I", data, mvhd + 16)[0]
    media_scale = struct.unpack_from(">I", data, mdhd + 16)[0]
    struct.pack_into(">I", data, mvhd + 20, 10 * 3600 * movie_scale)
    struct.pack_into(">I", data, tkhd + 24, 10 * 3600 * movie_scale)
    struct.pack_into(">I", data, mdhd + 20, 10 * 3600 * media_scale)
    p = d / "ten_hours.mp4"
    p.write_bytes(bytes(data))
    return p


def one_frame(d: Path) -> Path:
    return write_video(d / "one_frame.mp4", frames=1)


def unsupported_codec(d: Path) -> Path:
    """A real, decodable FFV1 (lossless) AVI: a codec outside the allow-list."""
    return write_video(d / "ffv1.avi", frames=10, fourcc="FFV1")


def good(d: Path) -> Path:
    return write_video(d / "good.mp4", frames=30, fps=10.0)


CORPUS: dict[str, Callable[[Path], Path]] = {
    "empty": empty,
    "text": text_renamed,
    "zip_bomb": zip_bomb,
    "truncated": truncated_mp4,
    "no_video_stream": audio_only_avi,
    "absurd_resolution": absurd_resolution,
    "ten_hours": ten_hour_claim,
    "ten_hours_mp4": ten_hour_mp4,
    "one_frame": one_frame,
    "unsupported_codec": unsupported_codec,
}
