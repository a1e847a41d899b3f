"""`store.json`: a store as data (ARCHITECTURE decision 6).

Store frame: x to the right, y up, metres, origin at the floor plan's bottom-left.
Images map to it through `pixel_to_metre`, a 2x3 affine matrix applied to (col, row, 1).
"""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import BaseModel, Field, field_validator, model_validator

Point = tuple[float, float]


class Obstacle(BaseModel):
    """Something a cart cannot pass through (shelf, wall, checkout counter)."""

    kind: str = Field(description="shelf | wall | checkout | other")
    polygon: list[Point] = Field(min_length=3)
    height_m: float = Field(1.8, gt=0)
    department: str | None = None


class Zone(BaseModel):
    """A named area of the floor; zone ids are 0..n-1 and index the classifier's logits."""

    id: int = Field(ge=0)
    name: str = Field(min_length=1, max_length=80)
    department: str = Field(min_length=1, max_length=80)
    color: str = Field(pattern=r"^#[0-9a-fA-F]{6}$")
    polygon: list[Point] = Field(min_length=3)


class ImageRef(BaseModel):
    """An image beside store.json and its pixel-to-metre transform."""

    file: str
    width_px: int = Field(gt=0)
    height_px: int = Field(gt=0)
    pixel_to_metre: list[list[float]] = Field(description="2x3 affine: [x, y] = A @ [col, row, 1]")

    @field_validator("pixel_to_metre")
    @classmethod
    def _shape(cls, v: list[list[float]]) -> list[list[float]]:
        if len(v) != 2 or any(len(r) != 3 for r in v):
            raise ValueError("pixel_to_metre must be a 2x3 matrix")
        return v


class StoreSpec(BaseModel):
    """Everything the product knows about a store's geometry."""

    schema_version: int = 1
    slug: str = Field(pattern=r"^[a-z0-9][a-z0-9_-]{0,62}$")
    name: str = Field(min_length=1, max_length=120)
    width_m: float = Field(gt=0, le=1000)
    height_m: float = Field(gt=0, le=1000)
    floorplan: ImageRef | None = None
    zones_image: ImageRef | None = None
    obstacles: list[Obstacle] = Field(default_factory=list)
    zones: list[Zone] = Field(min_length=1)
    entrance: Point | None = None
    exit: Point | None = None
    checkouts: list[Point] = Field(default_factory=list)
    camera_height_m: float = 1.0

    @model_validator(mode="after")
    def _zone_ids_dense(self) -> StoreSpec:
        ids = sorted(z.id for z in self.zones)
        if ids != list(range(len(ids))):
            raise ValueError("zone ids must be 0..n-1 without gaps")
        return self

    @classmethod
    def load(cls, path: Path) -> StoreSpec:
        """Read and validate a store.json."""
        return cls.model_validate(json.loads(Path(path).read_text()))

    def dump(self, path: Path) -> None:
        """Write store.json with stable formatting (same input, same bytes)."""
        Path(path).write_text(
            json.dumps(self.model_dump(mode="json"), indent=2, sort_keys=True) + "\n"
        )
