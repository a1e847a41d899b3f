"""Accounts: create, look up, authenticate and change users."""

from __future__ import annotations

import re

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.accounts.models import Role, User
from backend.accounts.passwords import hash_password, verify_password
from backend.db.base import utcnow

USERNAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._@-]{0,79}$")
MIN_PASSWORD = 8
MAX_PASSWORD = 1024
# Verified against when the user does not exist, so timing does not reveal valid names.
_DUMMY_HASH = hash_password("not-a-real-password-for-timing")


def get_user_by_name(db: Session, username: str) -> User | None:
    if "\x00" in username:
        return None  # PostgreSQL text cannot hold NUL, and no username does
    return db.execute(select(User).where(User.username == username)).scalar_one_or_none()


def check_password_rules(password: str) -> None:
    if len(password) < MIN_PASSWORD:
        raise ValueError(f"a password needs at least {MIN_PASSWORD} characters")
    if len(password) > MAX_PASSWORD:
        raise ValueError(f"a password may have at most {MAX_PASSWORD} characters")


def create_user(db: Session, *, username: str, password: str, role: Role) -> User:
    """Add a user; ValueError if the name is invalid or taken, or the password too short."""
    if not USERNAME_RE.fullmatch(username):
        raise ValueError(
            "a username is 1-80 letters, digits or . _ @ - and starts with a letter or digit"
        )
    check_password_rules(password)
    if get_user_by_name(db, username) is not None:
        raise ValueError(f"user {username!r} already exists")
    user = User(username=username, password_hash=hash_password(password), role=Role(role).value)
    db.add(user)
    db.flush()
    return user


def authenticate(db: Session, username: str, password: str) -> User | None:
    """The active user with this name and password, else None (same cost either way)."""
    user = get_user_by_name(db, username) if len(password) <= MAX_PASSWORD else None
    if user is None:
        verify_password(_DUMMY_HASH, password[:MAX_PASSWORD])
        return None
    if not verify_password(user.password_hash, password) or not user.is_active:
        return None
    user.last_login_at = utcnow()
    return user


def list_users(db: Session) -> list[User]:
    return list(db.execute(select(User).order_by(User.id)).scalars())


def active_admins(db: Session) -> int:
    return int(
        db.execute(
            select(func.count())
            .select_from(User)
            .where(User.role == Role.admin.value, User.is_active.is_(True))
        ).scalar_one()
    )


def update_user(
    db: Session,
    user: User,
    *,
    role: Role | None = None,
    is_active: bool | None = None,
    password: str | None = None,
) -> User:
    """Change a user's role, activity or password; each change revokes their sessions and tokens."""
    demoting = role is not None and role != Role.admin and user.role == Role.admin.value
    disabling = is_active is False and user.role == Role.admin.value and user.is_active
    if (demoting or disabling) and active_admins(db) <= 1:
        raise ValueError("this is the last active admin; make another admin first")
    changed = False
    if role is not None and role.value != user.role:
        user.role, changed = role.value, True
    if is_active is not None and is_active != user.is_active:
        user.is_active, changed = is_active, True
    if password is not None:
        check_password_rules(password)
        user.password_hash, changed = hash_password(password), True
    if changed:
        revoke_sessions(user)
        revoke_tokens(user)
    db.flush()
    return user


def revoke_sessions(user: User) -> None:
    user.session_version = (user.session_version or 0) + 1


def revoke_tokens(user: User) -> None:
    user.token_version = (user.token_version or 0) + 1
