"""API shapes for stores and zones."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class ZoneOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    zone_index: int
    name: str
    department: str
    color: str
    polygon: list[list[float]]


class StoreOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: str
    name: str
    width_m: float
    height_m: float
    floorplan_url: str | None
    zones_image_url: str | None
    floorplan_pixel_to_metre: list[list[float]] | None
    obstacles: list[dict[str, object]]
    zones: list[ZoneOut]
    has_model: bool = False


class ZoneIn(BaseModel):
    zone_index: int = Field(ge=0, le=255)
    name: str = Field(min_length=1, max_length=80)
    department: str = Field(min_length=1, max_length=80)
    color: str = Field(pattern=r"^#[0-9a-fA-F]{6}$")
    polygon: list[tuple[float, float]] = Field(min_length=3, max_length=500)


class StoreCreate(BaseModel):
    slug: str = Field(pattern=r"^[a-z0-9][a-z0-9_-]{0,62}$")
    name: str = Field(min_length=1, max_length=120)
    width_m: float = Field(gt=0, le=1000)
    height_m: float = Field(gt=0, le=1000)
    zones: list[ZoneIn] | None = Field(None, max_length=256)
