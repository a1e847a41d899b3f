"""Alias of ``backend.domain.spec`` for older imports; new code imports the domain."""

from backend.domain.spec import ImageRef, Obstacle, Point, StoreSpec, Zone

__all__ = ["ImageRef", "Obstacle", "Point", "StoreSpec", "Zone"]
