"""Stream a multipart upload to disk in chunks, hashing as it goes (never whole in memory)."""

from __future__ import annotations

import hashlib
import os
import uuid
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from pathlib import Path

from python_multipart.multipart import MultipartParser, parse_options_header


class UploadError(ValueError):
    """A rejected upload; status is the HTTP status to answer with."""

    def __init__(self, message: str, status: int = 400) -> None:
        super().__init__(message)
        self.status = status


@dataclass
class ReceivedUpload:
    fields: dict[str, str] = field(default_factory=dict)
    filename: str | None = None
    temp_path: Path | None = None
    size: int = 0
    sha256: str = ""
    head: bytes = b""


MAX_FIELD_BYTES = 4096


async def receive_multipart(
    content_type: str,
    chunks: AsyncIterator[bytes],
    *,
    tmp_dir: Path,
    max_bytes: int,
    file_field: str = "file",
) -> ReceivedUpload:
    """Parse multipart/form-data from an async byte stream; the file part goes to tmp_dir."""
    ctype, params = parse_options_header(content_type)
    if ctype != b"multipart/form-data" or b"boundary" not in params:
        raise UploadError("send the video as multipart/form-data with a 'file' part", 415)
    tmp_dir.mkdir(parents=True, exist_ok=True)
    out = ReceivedUpload()
    hasher = hashlib.sha256()
    state: dict[str, object] = {"name": None, "filename": None, "buf": bytearray(), "fh": None}
    header_field = bytearray()
    header_value = bytearray()
    headers: dict[str, str] = {}
    errors: list[UploadError] = []

    def on_part_begin() -> None:
        headers.clear()
        state.update(name=None, filename=None, buf=bytearray(), fh=None)

    def on_header_field(data: bytes, start: int, end: int) -> None:
        header_field.extend(data[start:end])

    def on_header_value(data: bytes, start: int, end: int) -> None:
        header_value.extend(data[start:end])

    def on_header_end() -> None:
        headers[header_field.decode("latin-1").lower()] = header_value.decode("latin-1")
        header_field.clear()
        header_value.clear()

    def on_headers_finished() -> None:
        _, disp = parse_options_header(headers.get("content-disposition", ""))
        name = disp.get(b"name", b"").decode("utf-8", "replace")
        state["name"] = name
        if name == file_field:
            if out.temp_path is not None:
                errors.append(UploadError("send one file per upload"))
                return
            fname = disp.get(b"filename", b"upload").decode("utf-8", "replace")
            out.filename = os.path.basename(fname.replace("\\", "/"))[:255] or "upload"
            out.temp_path = tmp_dir / f"{uuid.uuid4().hex}.part"
            state["fh"] = open(out.temp_path, "wb")  # noqa: SIM115 (closed in on_part_end)

    def on_part_data(data: bytes, start: int, end: int) -> None:
        if errors:
            return
        chunk = data[start:end]
        fh = state["fh"]
        if fh is not None:
            out.size += len(chunk)
            if out.size > max_bytes:
                errors.append(
                    UploadError(
                        f"the file is larger than the upload limit of {max_bytes} bytes", 413
                    )
                )
                return
            if len(out.head) < 64:
                out.head += chunk[: 64 - len(out.head)]
            hasher.update(chunk)
            fh.write(chunk)  # type: ignore[attr-defined]
        else:
            buf = state["buf"]
            assert isinstance(buf, bytearray)
            buf.extend(chunk)
            if len(buf) > MAX_FIELD_BYTES:
                errors.append(UploadError("a form field is too long"))

    def on_part_end() -> None:
        fh = state["fh"]
        if fh is not None:
            fh.flush()  # type: ignore[attr-defined]
            os.fsync(fh.fileno())  # type: ignore[attr-defined]
            fh.close()  # type: ignore[attr-defined]
            state["fh"] = None
        elif state["name"]:
            buf = state["buf"]
            assert isinstance(buf, bytearray)
            if b"\x00" in buf:  # no real value has one, and PostgreSQL text cannot hold it
                errors.append(
                    UploadError(f"form field {state['name']!r} contains a NUL character", 422)
                )
                return
            out.fields[str(state["name"])] = buf.decode("utf-8", "replace")

    parser = MultipartParser(
        params[b"boundary"],
        callbacks={  # type: ignore[arg-type]
            "on_part_begin": on_part_begin,
            "on_part_data": on_part_data,
            "on_part_end": on_part_end,
            "on_header_field": on_header_field,
            "on_header_value": on_header_value,
            "on_header_end": on_header_end,
            "on_headers_finished": on_headers_finished,
        },
    )
    try:
        async for chunk in chunks:
            parser.write(chunk)
            if errors:
                break
        if not errors:
            parser.finalize()
    except UploadError:
        raise
    except Exception as exc:
        errors.append(UploadError(f"malformed multipart body: {exc}"))
    finally:
        fh = state["fh"]
        if fh is not None:
            fh.close()  # type: ignore[attr-defined]
    if errors:
        discard(out)
        raise errors[0]
    if out.temp_path is None:
        raise UploadError("no 'file' part in the upload")
    out.sha256 = hasher.hexdigest()
    return out


def discard(upload: ReceivedUpload) -> None:
    """Delete an upload's temp file, if any."""
    if upload.temp_path is not None:
        upload.temp_path.unlink(missing_ok=True)
