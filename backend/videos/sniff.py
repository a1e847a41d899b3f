"""Container detection from magic bytes (no decoder needed, so the API can check uploads)."""

from __future__ import annotations

ALLOWED_CONTAINERS = ("mp4", "mov", "webm", "mkv", "avi")


def sniff_container(head: bytes) -> str | None:
    """The container named by a file's first bytes, or None if it is not a video we accept."""
    if len(head) >= 12 and head[4:8] == b"ftyp":
        brand = head[8:12]
        return "mov" if brand == b"qt  " else "mp4"
    if len(head) >= 8 and head[4:8] in (b"moov", b"mdat", b"wide", b"free"):
        return "mov"
    if head[:4] == b"\x1a\x45\xdf\xa3":
        return "webm" if b"webm" in head[:64] else "mkv"
    if head[:4] == b"RIFF" and head[8:12] == b"AVI ":
        return "avi"
    return None


def describe_unknown(head: bytes) -> str:
    """A human hint at what a rejected file really is."""
    if not head:
        return "the file is empty"
    if head[:2] == b"PK":
        return "it is a ZIP archive, not a video"
    if head[:3] == b"\x1f\x8b\x08":
        return "it is a gzip archive, not a video"
    if head[:3] == b"BZh" or head[:6] == b"\xfd7zXZ\x00" or head[:4] == b"7z\xbc\xaf":
        return "it is a compressed archive, not a video"
    if head[:4] == b"\x89PNG" or head[:3] == b"\xff\xd8\xff":
        return "it is a still image, not a video"
    try:
        head[:512].decode("utf-8")
        return "it looks like a text file, not a video"
    except UnicodeDecodeError:
        return "its format is not one of " + ", ".join(ALLOWED_CONTAINERS)
