"""Accounts: create and look up users."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.accounts.models import Role, User
from backend.accounts.passwords import hash_password


def get_user_by_name(db: Session, username: str) -> User | None:
    return db.execute(select(User).where(User.username == username)).scalar_one_or_none()


def create_user(db: Session, *, username: str, password: str, role: Role) -> User:
    """Add a user; ValueError if the name is taken or the password too short."""
    if len(password) < 8:
        raise ValueError("a password needs at least 8 characters")
    if get_user_by_name(db, username) is not None:
        raise ValueError(f"user {username!r} already exists")
    user = User(username=username, password_hash=hash_password(password), role=role.value)
    db.add(user)
    db.flush()
    return user
