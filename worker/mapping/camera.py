"""The cart camera: pinhole intrinsics of the mapping videos."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Intrinsics:
    width: int = 320
    height: int = 240
    hfov_deg: float = 90.0
    height_m: float = 1.0  # camera above the floor, level

    @property
    def f(self) -> float:
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def cx(self) -> float:
        return self.width / 2.0

    @property
    def cy(self) -> float:
        return self.height / 2.0

    def scaled_to(self, width: int, height: int) -> Intrinsics:
        return Intrinsics(width, height, self.hfov_deg, self.height_m)
