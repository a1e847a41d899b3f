"""The render pool: frames rendered independently, in forked worker processes or in-process.

Each chunk comes back in order, so the output does not depend on the worker count.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from backend.domain.spec import StoreSpec
from worker.sim.presets import Preset
from worker.sim.render import Conditions, Renderer


@dataclass(frozen=True)
class FrameJob:
    x: float
    y: float
    u: float
    v: float
    cond: Conditions


_R: Renderer | None = None


def _init(spec_json: str, width: int, height: int, seed: int) -> None:
    global _R
    _R = Renderer(StoreSpec.model_validate_json(spec_json), width, height, seed=seed)


def encode_frames(jobs: Sequence[FrameJob], jpeg_quality: int) -> list[tuple[bytes, bytes]]:
    assert _R is not None
    out = []
    for j in jobs:
        rgb, depth = _R.render(j.x, j.y, j.u, j.v, j.cond)
        _ok, jpg = cv2.imencode(".jpg", rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
        mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)
        _ok, png = cv2.imencode(".png", mm, [cv2.IMWRITE_PNG_COMPRESSION, 3])
        out.append((jpg.tobytes(), png.tobytes()))
    return out


def render_rgb(jobs: Sequence[FrameJob]) -> list[np.ndarray]:
    assert _R is not None
    return [_R.render(j.x, j.y, j.u, j.v, j.cond)[0] for j in jobs]


def render_rgb_depth(jobs: Sequence[FrameJob]) -> list[tuple[np.ndarray, bytes]]:
    """RGB frames and their depth as 16-bit PNG bytes (millimetres), for the mapping videos."""
    assert _R is not None
    out = []
    for j in jobs:
        rgb, depth = _R.render(j.x, j.y, j.u, j.v, j.cond)
        mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)
        _ok, png = cv2.imencode(".png", mm, [cv2.IMWRITE_PNG_COMPRESSION, 3])
        out.append((rgb, png.tobytes()))
    return out


class Pool:
    """Runs render chunks in order, in-process for one worker, else in forked processes."""

    def __init__(self, spec: StoreSpec, preset: Preset, seed: int, workers: int) -> None:
        self.args = (spec.model_dump_json(), preset.width, preset.height, seed)
        self.workers = workers
        self.ex: cf.ProcessPoolExecutor | None = None
        if workers > 1:
            ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
            self.ex = cf.ProcessPoolExecutor(
                workers, mp_context=ctx, initializer=_init, initargs=self.args
            )
        else:
            _init(*self.args)

    def map(
        self, fn: Callable[..., list], chunks: list[list[FrameJob]], *extra: object
    ) -> Iterator[list]:
        if self.ex is None:
            for c in chunks:
                yield fn(c, *extra)
        else:
            yield from self.ex.map(fn, chunks, *[[e] * len(chunks) for e in extra])

    def close(self) -> None:
        if self.ex is not None:
            self.ex.shutdown()


def chunks(items: list[FrameJob], size: int = 24) -> list[list[FrameJob]]:
    return [items[i : i + size] for i in range(0, len(items), size)]
