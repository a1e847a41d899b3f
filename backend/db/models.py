"""Imports every model so metadata (Alembic, tests) sees all tables."""

from backend.accounts.models import User
from backend.db.base import Base
from backend.jobs.models import Job
from backend.mapping.models import MappingVideo
from backend.modelversions.models import ModelVersion
from backend.sessions.models import CartSession
from backend.stores.models import Store, StoreZone
from backend.videos.models import Video

__all__ = [
    "Base",
    "CartSession",
    "Job",
    "MappingVideo",
    "ModelVersion",
    "Store",
    "StoreZone",
    "User",
    "Video",
]
