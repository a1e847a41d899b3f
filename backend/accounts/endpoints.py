"""Sign-in (session cookie + CSRF, or bearer tokens) and user management routes."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Request, Response

from backend.accounts import service, tokens
from backend.accounts.models import User
from backend.accounts.ratelimit import SlidingWindowLimiter
from backend.accounts.schemas import (
    LoginIn,
    LoginOut,
    MeOut,
    PermissionTable,
    TokenIn,
    TokenOut,
    UserCreate,
    UserDetail,
    UserOut,
    UserPatch,
)
from backend.api.deps import CurrentUser, DbSession, SettingsDep
from backend.api.security import CSRF_COOKIE, MAX_DB_INT, SESSION_COOKIE, permission_table
from backend.core.settings import Settings

router = APIRouter(tags=["auth"])

# Many names from one address (password spraying) are limited too, more loosely.
IP_FACTOR = 4


def _limiters(request: Request, settings: Settings) -> tuple[SlidingWindowLimiter, ...]:
    state = request.app.state
    if getattr(state, "login_limiters", None) is None:
        rate = settings.login_rate_per_minute
        state.login_limiters = (
            SlidingWindowLimiter(rate),
            SlidingWindowLimiter(rate * IP_FACTOR),
        )
    return state.login_limiters  # type: ignore[no-any-return]


def _secure(request: Request, settings: Settings) -> bool:
    if settings.cookie_secure is not None:
        return settings.cookie_secure
    return request.url.scheme == "https" or settings.public_url.startswith("https://")


@router.post(
    "/api/auth/login",
    response_model=LoginOut,
    responses={401: {"description": "wrong credentials"}, 429: {"description": "too many"}},
)
def login(
    body: LoginIn, request: Request, response: Response, db: DbSession, settings: SettingsDep
) -> LoginOut:
    """Sign in: sets the session cookie and the CSRF cookie; send the CSRF token as X-CSRF-Token."""
    ip = request.client.host if request.client else "?"
    by_user, by_ip = _limiters(request, settings)
    user_key, ip_key = f"{body.username.lower()}|{ip}", ip
    wait = by_user.retry_after(user_key) or by_ip.retry_after(ip_key)
    if wait is not None:
        raise HTTPException(
            429,
            f"too many sign-in attempts; try again in {wait} s",
            headers={"Retry-After": str(wait)},
        )
    user = service.authenticate(db, body.username, body.password)
    if user is None:
        by_user.fail(user_key)
        by_ip.fail(ip_key)
        raise HTTPException(401, "wrong username or password")
    by_user.clear(user_key)
    lifetime = settings.session_hours * 3600
    token, _ = tokens.issue(settings.secret_key, user, "session", lifetime)
    csrf = tokens.csrf_for(settings.secret_key, token)
    secure = _secure(request, settings)
    response.set_cookie(
        SESSION_COOKIE, token, max_age=int(lifetime), httponly=True, samesite="lax", secure=secure
    )
    response.set_cookie(
        CSRF_COOKIE, csrf, max_age=int(lifetime), httponly=False, samesite="lax", secure=secure
    )
    return LoginOut(user=_me(user), csrf_token=csrf)


@router.post("/api/auth/logout", status_code=204)
def logout(user: CurrentUser, response: Response) -> Response:
    """Sign out: ends every browser session of this user (bearer tokens stay valid)."""
    service.revoke_sessions(user)
    response.status_code = 204
    response.delete_cookie(SESSION_COOKIE)
    response.delete_cookie(CSRF_COOKIE)
    return response


def _me(user: User) -> MeOut:
    return MeOut(
        **UserOut.model_validate(user).model_dump(),
        permissions=PermissionTable.model_validate(permission_table()),
    )


@router.get("/api/auth/me", response_model=MeOut)
def me(user: CurrentUser) -> MeOut:
    """The signed-in user, and which roles may use each part of the product."""
    return _me(user)


@router.post("/api/auth/tokens", response_model=TokenOut, status_code=201)
def create_token(
    body: TokenIn, user: CurrentUser, db: DbSession, settings: SettingsDep
) -> TokenOut:
    """A bearer token for scripts (`Authorization: Bearer <token>`), for you or another user."""
    target = user
    if body.username is not None:
        found = service.get_user_by_name(db, body.username)
        if found is None or not found.is_active:
            raise HTTPException(404, f"no active user {body.username!r}")
        target = found
    days = body.days or settings.token_days
    token, expires = tokens.issue(settings.secret_key, target, "bearer", days * 86400)
    return TokenOut(
        token=token,
        user=UserOut.model_validate(target),
        expires_at=datetime.fromtimestamp(expires, UTC),
    )


@router.get("/api/users", response_model=list[UserDetail])
def list_users(db: DbSession) -> list[User]:
    """All accounts."""
    return service.list_users(db)


@router.post("/api/users", response_model=UserDetail, status_code=201)
def create_user(body: UserCreate, db: DbSession) -> User:
    """Create an account with one role."""
    try:
        return service.create_user(
            db, username=body.username, password=body.password, role=body.role
        )
    except ValueError as exc:
        status = 409 if "already exists" in str(exc) else 422
        raise HTTPException(status, str(exc)) from exc


@router.patch("/api/users/{user_id}", response_model=UserDetail)
def update_user(
    user_id: Annotated[int, Path(ge=1, le=MAX_DB_INT)], body: UserPatch, db: DbSession
) -> User:
    """Change an account's role, activity or password (its sessions and tokens end)."""
    target = db.get(User, user_id)
    if target is None:
        raise HTTPException(404, f"no user {user_id}")
    try:
        return service.update_user(
            db, target, role=body.role, is_active=body.is_active, password=body.password
        )
    except ValueError as exc:
        raise HTTPException(409, str(exc)) from exc
