"""API shapes for stores and zones."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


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
