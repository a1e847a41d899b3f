"""Annotated dependency aliases, so route signatures stay one line."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Request
from sqlalchemy.orm import Session
from starlette.requests import HTTPConnection

from backend.accounts.models import User
from backend.analytics.db import AnalyticsDB
from backend.core.settings import Settings, get_settings
from backend.db.session import session_scope


def get_db(request: HTTPConnection) -> Iterator[Session]:
    """A metadata DB session for one request, committed when the route function returns.

    Used with scope="function" (see DbSession): FastAPI then runs the commit after the route
    and its response serialization but *before* the response is sent, so a write is only
    acknowledged once it is durable, and a commit that fails (busy timeout, a deferred
    constraint, a serialization error) answers 500 instead of a 2xx that lost the write. With
    the default "request" scope the commit ran after the client already had its 2xx."""
    settings: Settings = request.app.state.settings
    # a websocket has no method: it only reads
    writes = request.scope.get("method", "GET") not in ("GET", "HEAD", "OPTIONS")
    with session_scope(settings.sqlalchemy_url, writes=writes) as db:
        yield db


def get_analytics(request: Request) -> AnalyticsDB:
    """The API process's single DuckDB owner."""
    return request.app.state.analytics  # type: ignore[no-any-return]


def get_app_settings(request: Request) -> Settings:
    return request.app.state.settings  # type: ignore[no-any-return]


def get_current_user(request: Request) -> User:
    """The user backend.api.security.authorize signed in for this request."""
    user = getattr(request.state, "user", None)
    if user is None:
        raise HTTPException(401, "sign in first", headers={"WWW-Authenticate": "Bearer"})
    return user  # type: ignore[no-any-return]


DbSession = Annotated[Session, Depends(get_db, scope="function")]
CurrentUser = Annotated[User, Depends(get_current_user)]
Analytics = Annotated[AnalyticsDB, Depends(get_analytics)]
SettingsDep = Annotated[Settings, Depends(get_app_settings)]

__all__ = ["Analytics", "CurrentUser", "DbSession", "SettingsDep", "get_settings"]
