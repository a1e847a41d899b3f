"""User accounts with one role each."""

from __future__ import annotations

import enum
from datetime import datetime

from sqlalchemy import Boolean, Integer, String
from sqlalchemy.orm import Mapped, mapped_column

from backend.db.base import Base, UTCDateTime, utcnow


class Role(enum.StrEnum):
    admin = "admin"
    manager = "manager"  # views
    analyst = "analyst"  # views and exports
    uploader = "uploader"  # uploads and their own jobs


class User(Base):
    __tablename__ = "users"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    username: Mapped[str] = mapped_column(String(80), unique=True)
    password_hash: Mapped[str] = mapped_column(String(255))
    role: Mapped[str] = mapped_column(String(16))
    is_active: Mapped[bool] = mapped_column(Boolean, default=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    last_login_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    # Bumped on logout and on password, role or activity changes: older browser sessions die.
    session_version: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    # Bumped on password, role or activity changes and on token revocation: older tokens die.
    token_version: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
