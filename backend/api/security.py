"""Who may call what: one policy table, enforced by one dependency on every API router.

`authorize` looks up the matched route template and method in POLICY. A route with no
entry is open to admins only, and tests/security/test_route_access.py fails on it, so no
route can be added without a decision about who may call it.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from fastapi import HTTPException, Request
from sqlalchemy.orm import Session
from starlette.requests import HTTPConnection

from backend.accounts import tokens
from backend.accounts.models import Role, User
from backend.api.deps import DbSession
from backend.core.settings import Settings
from backend.jobs.models import Job
from backend.sessions.models import CartSession
from backend.videos.models import Video

SESSION_COOKIE = "egocart_session"
CSRF_COOKIE = "egocart_csrf"
CSRF_HEADER = "X-CSRF-Token"
UNSAFE = frozenset({"POST", "PUT", "PATCH", "DELETE"})
# The largest integer id column value (PostgreSQL INTEGER); larger ones overflow the driver.
MAX_DB_INT = 2**31 - 1


class Access(enum.Enum):
    ALL = "all"
    OWN = "own"  # only rows the user created (their uploads, their jobs, their sessions)


Rule = dict[Role, Access]


@dataclass(frozen=True)
class Public:
    """Open to anyone, signed in or not."""


PUBLIC = Public()
SIGNED_IN: Rule = {r: Access.ALL for r in Role}
ADMIN_ONLY: Rule = {}
VIEW: Rule = {Role.manager: Access.ALL, Role.analyst: Access.ALL}
VIEW_OR_OWN: Rule = {**VIEW, Role.uploader: Access.OWN}
VIEW_AND_UPLOADER: Rule = {**VIEW, Role.uploader: Access.ALL}
EXPORT: Rule = {Role.analyst: Access.ALL}

# (method, route template) -> who may call it. Admins may call everything.
POLICY: dict[tuple[str, str], Rule | Public] = {
    ("GET", "/api/health"): PUBLIC,
    ("POST", "/api/auth/login"): PUBLIC,
    ("POST", "/api/auth/logout"): SIGNED_IN,
    ("GET", "/api/auth/me"): SIGNED_IN,
    ("POST", "/api/auth/tokens"): ADMIN_ONLY,
    ("GET", "/api/users"): ADMIN_ONLY,
    ("POST", "/api/users"): ADMIN_ONLY,
    ("PATCH", "/api/users/{user_id}"): ADMIN_ONLY,
    ("GET", "/api/stores"): VIEW_AND_UPLOADER,
    ("POST", "/api/stores"): ADMIN_ONLY,
    ("PUT", "/api/stores/{store_id}/zones"): ADMIN_ONLY,
    ("PUT", "/api/stores/{store_id}/floorplan"): ADMIN_ONLY,
    ("GET", "/api/stores/{store_id}"): VIEW_AND_UPLOADER,
    ("GET", "/api/stores/{store_id}/floorplan.png"): VIEW_AND_UPLOADER,
    ("GET", "/api/stores/{store_id}/zones.png"): VIEW_AND_UPLOADER,
    ("POST", "/api/videos"): {Role.uploader: Access.ALL},
    ("GET", "/api/videos"): VIEW_OR_OWN,
    ("GET", "/api/videos/{video_id}"): VIEW_OR_OWN,
    ("GET", "/api/jobs"): VIEW_OR_OWN,
    ("GET", "/api/jobs/{job_id}"): VIEW_OR_OWN,
    ("POST", "/api/jobs/{job_id}/cancel"): {Role.uploader: Access.OWN},
    ("GET", "/api/sessions"): VIEW_OR_OWN,
    ("GET", "/api/sessions/{session_id}"): VIEW_OR_OWN,
    ("GET", "/api/sessions/{session_id}/trajectory"): VIEW_OR_OWN,
    ("POST", "/api/sessions/{session_id}/include"): ADMIN_ONLY,
    ("GET", "/api/sessions/{session_id}/trajectory.csv"): EXPORT,
    ("GET", "/api/sessions/{session_id}/frames"): VIEW_OR_OWN,
    ("GET", "/api/sessions/{session_id}/frames/{frame_index}.jpg"): VIEW_OR_OWN,
    # Opens the session's 3D viewer: a view, though it starts a viewer process.
    ("POST", "/api/sessions/{session_id}/scene"): VIEW_OR_OWN,
    # Store onboarding (issue 13): the admin uploads, maps, corrects and accepts; the store
    # page shows everyone who sees the store its onboarding state.
    ("POST", "/api/stores/{store_id}/mapping-videos"): ADMIN_ONLY,
    ("GET", "/api/stores/{store_id}/mapping-videos"): VIEW_AND_UPLOADER,
    ("POST", "/api/stores/{store_id}/mapping-videos/{video_id}/depth"): ADMIN_ONLY,
    ("POST", "/api/stores/{store_id}/mapping-videos/{video_id}/map"): ADMIN_ONLY,
    ("GET", "/api/stores/{store_id}/mapping"): VIEW_AND_UPLOADER,
    ("POST", "/api/stores/{store_id}/mapping/pieces/{piece_id}/points"): ADMIN_ONLY,
    ("POST", "/api/stores/{store_id}/mapping/pieces/{piece_id}/transform"): ADMIN_ONLY,
    ("POST", "/api/stores/{store_id}/mapping/accept"): ADMIN_ONLY,
    # A store's model versions with their validation figures: seen with the store, switched
    # by admins (the mapping page gates its button on "setup", so the rule must be the same).
    ("GET", "/api/stores/{store_id}/models"): VIEW_AND_UPLOADER,
    ("POST", "/api/stores/{store_id}/models/{version}/activate"): ADMIN_ONLY,
    # The 3D viewer through the API's origin: its page, files and websocket (proxied).
    ("GET", "/api/sessions/{session_id}/scene/{path:path}"): VIEW_OR_OWN,
    ("GET", "/api/sessions/{session_id}/scene"): VIEW_OR_OWN,  # the viewer's websocket
}

# Route families decided as a whole (longest prefix wins): every analytics GET is a view,
# every GET under the export prefix an export. Other methods there need their own entry.
PREFIX_POLICY: dict[tuple[str, str], Rule] = {
    ("GET", "/api/analytics/export/"): EXPORT,
    ("GET", "/api/analytics/"): VIEW,
}


# Each part of the product the frontend offers, and the route that decides who may use it: the
# navigation and the "you need the X role" pages are computed from the same policy as the API.
PERMISSION_ROUTES: dict[str, tuple[str, str]] = {
    "view": ("GET", "/api/analytics/"),
    "sessions": ("GET", "/api/sessions"),
    "export": ("GET", "/api/analytics/export/"),
    "upload": ("POST", "/api/videos"),
    "setup": ("POST", "/api/stores"),
}


def permission_table() -> dict[str, list[Role]]:
    """Permission -> the roles whose policy lets them call its route (admin always)."""
    out: dict[str, list[Role]] = {}
    for name, (method, path) in PERMISSION_ROUTES.items():
        rule = policy_for(method, path)
        allowed = set(Role) if isinstance(rule, Public) else {Role.admin, *(rule or {})}
        out[name] = [r for r in Role if r in allowed]
    return out


def policy_for(method: str, path: str) -> Rule | Public | None:
    """The policy entry of a route template, or None if nobody decided (admins only)."""
    method = "GET" if method == "HEAD" else method
    if (method, path) in POLICY:
        return POLICY[(method, path)]
    matches = [(p, r) for (m, p), r in PREFIX_POLICY.items() if m == method and path.startswith(p)]
    if matches:
        return max(matches, key=lambda pr: len(pr[0]))[1]
    return None


def _settings(request: HTTPConnection) -> Settings:
    return request.app.state.settings  # type: ignore[no-any-return]


def identify(request: HTTPConnection, db: Session) -> tuple[User | None, str | None]:
    """The signed-in user and how ("bearer" or "cookie"), from a bearer token or the cookie."""
    secret = _settings(request).secret_key
    auth = request.headers.get("authorization", "")
    if auth:
        scheme, _, value = auth.partition(" ")
        if scheme.lower() != "bearer":
            return None, None
        claims = tokens.read(secret, value.strip(), "bearer")
        via = "bearer"
    else:
        claims = tokens.read(secret, request.cookies.get(SESSION_COOKIE, ""), "session")
        via = "cookie"
    if claims is None:
        return None, None
    user = db.get(User, claims.user_id)
    if user is None or not tokens.still_valid(claims, user):
        return None, None
    return user, via


def check_csrf(request: HTTPConnection) -> None:
    """Double submit: the header must equal the cookie, and both must belong to this session."""
    header = request.headers.get(CSRF_HEADER, "")
    cookie = request.cookies.get(CSRF_COOKIE, "")
    expected = tokens.csrf_for(
        _settings(request).secret_key, request.cookies.get(SESSION_COOKIE, "")
    )
    if not header or not tokens.same(header, cookie) or not tokens.same(header, expected):
        raise HTTPException(403, "CSRF token missing or wrong")


def _owner_of(db: Session, request: HTTPConnection) -> tuple[str, int | None] | None:
    """(what, uploader's user id) of the row a route's path names, or None if it names none."""
    params = request.path_params
    if "job_id" in params:
        try:
            job_id = int(params["job_id"])
        except ValueError:
            return None
        job = db.get(Job, job_id) if 0 < job_id <= MAX_DB_INT else None
        return ("job", job.created_by) if job else None
    if "video_id" in params:
        video = db.get(Video, str(params["video_id"]))
        return ("video", video.uploaded_by) if video else None
    if "session_id" in params:
        s = db.get(CartSession, str(params["session_id"]))
        if s is None:
            return None
        video = db.get(Video, s.video_id) if s.video_id else None
        return ("session", video.uploaded_by if video else None)
    return None


def _refuse_nul(request: HTTPConnection) -> None:
    """No real value holds a NUL character, and PostgreSQL cannot store one in text (a 500)."""
    values = [*request.path_params.values(), *request.query_params.values()]
    if any("\x00" in str(v) for v in values):
        raise HTTPException(422, "parameters may not contain NUL characters")


def authorize(request: HTTPConnection, db: DbSession) -> None:
    """Sign-in, CSRF and role check for the matched route; sets request.state.user(_id)."""
    _refuse_nul(request)
    route = request.scope.get("route")
    template = getattr(route, "path", request.url.path)
    # a websocket (the 3D view's proxy) has no method: it is a read, decided as a GET
    method = request.scope.get("method", "GET")
    rule = policy_for(method, template)
    user, via = identify(request, db)
    request.state.user = user
    request.state.user_id = user.id if user else None
    request.state.owner_only = None
    if isinstance(rule, Public):
        return
    if user is None:
        raise HTTPException(401, "sign in first", headers={"WWW-Authenticate": "Bearer"})
    if via == "cookie" and method in UNSAFE:
        check_csrf(request)
    role = Role(user.role)
    if role is Role.admin:
        return
    access = rule.get(role) if rule is not None else None
    if access is None:
        raise HTTPException(403, f"your role ({role.value}) may not do this")
    if access is Access.OWN:
        owner = _owner_of(db, request)
        if owner is not None and owner[1] != user.id:
            raise HTTPException(403, f"this {owner[0]} belongs to another user")
        request.state.owner_only = user.id


def owner_scope(request: Request) -> int | None:
    """The user id a list must be limited to (uploaders see their own rows), or None for all."""
    return getattr(request.state, "owner_only", None)
