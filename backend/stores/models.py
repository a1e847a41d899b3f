"""Stores and their zones."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, BigInteger, Float, ForeignKey, Integer, String, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column, relationship

from backend.db.base import Base, UTCDateTime, utcnow


class Store(Base):
    """A store: its size, floor plan (file + pixel-to-metre transform) and obstacles."""

    __tablename__ = "stores"

    id: Mapped[str] = mapped_column(String(64), primary_key=True)
    name: Mapped[str] = mapped_column(String(120))
    width_m: Mapped[float] = mapped_column(Float)
    height_m: Mapped[float] = mapped_column(Float)
    floorplan_file: Mapped[str | None] = mapped_column(String(500))
    floorplan_pixel_to_metre: Mapped[list[list[float]] | None] = mapped_column(JSON)
    zones_image_file: Mapped[str | None] = mapped_column(String(500))
    obstacles: Mapped[list[dict[str, Any]]] = mapped_column(JSON, default=list)
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    quota_bytes: Mapped[int | None] = mapped_column(BigInteger)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, onupdate=utcnow)

    zones: Mapped[list[StoreZone]] = relationship(
        back_populates="store", cascade="all, delete-orphan", order_by="StoreZone.zone_index"
    )


class StoreZone(Base):
    """A named zone (department area) of a store; zone_index is the classifier's class id."""

    __tablename__ = "zones"
    __table_args__ = (UniqueConstraint("store_id", "zone_index"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    store_id: Mapped[str] = mapped_column(ForeignKey("stores.id", ondelete="CASCADE"), index=True)
    zone_index: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(80))
    department: Mapped[str] = mapped_column(String(80))
    color: Mapped[str] = mapped_column(String(7))
    polygon: Mapped[list[list[float]]] = mapped_column(JSON)

    store: Mapped[Store] = relationship(back_populates="zones")
