"""Presets of the demo-store generator: resolution and how many runs, frames and sessions."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Preset:
    """Sizes of one generated store."""

    name: str
    width: int
    height: int
    train_runs: int
    test_runs: int
    train_frames: int
    test_frames: int
    sessions: int
    session_fps: float
    scope: str = "full"
    workers: int = 2
    # Shopper-like mapping trips added to the train split (diagonals, stops, departments in a
    # random order): the tours alone only see the store along its aisle lines.
    train_trips: int = 0
    # Shopper-like trips added to the test split (own stop spots, other than the mapping trips')
    test_trips: int = 0
    # Also write each session as VP8 WebM (what Chromium plays: the browser upload test uses the
    # tiny store's). Off for the larger presets: libvpx encoding in the writing process was about
    # 28 ms a frame, most of the demo preset's session time, and nothing reads those files.
    webm: bool = False


PRESETS: dict[str, Preset] = {
    "tiny": Preset("tiny", 160, 120, 2, 1, 240, 90, 1, 5.0, scope="small", workers=1, webm=True),
    "demo": Preset("demo", 320, 240, 4, 2, 3000, 1000, 5, 10.0, train_trips=6, test_trips=2),
    "egocart": Preset("egocart", 320, 240, 6, 3, 13360, 6171, 6, 10.0),  # the thesis' counts
    # the whole store at the localizer's input size, for comparing layouts quickly
    "small": Preset("small", 160, 120, 4, 2, 1500, 500, 4, 10.0, train_trips=3, test_trips=1),
}
