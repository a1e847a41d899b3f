"""Signed session and bearer tokens (itsdangerous), revocable through the user's version counters."""

from __future__ import annotations

import hashlib
import hmac
import secrets
import time
from dataclasses import dataclass
from typing import Literal

from itsdangerous import BadSignature, URLSafeSerializer

from backend.accounts.models import User

Kind = Literal["session", "bearer"]


@dataclass(frozen=True)
class TokenClaims:
    user_id: int
    version: int
    expires_at: float
    kind: Kind


def _serializer(secret_key: str, kind: Kind) -> URLSafeSerializer:
    return URLSafeSerializer(secret_key, salt=f"egocart-{kind}")


def issue(secret_key: str, user: User, kind: Kind, lifetime_s: float) -> tuple[str, float]:
    """A token for user; the nonce makes every token distinct. Returns (token, expiry epoch)."""
    version = user.session_version if kind == "session" else user.token_version
    expires = time.time() + lifetime_s
    payload = {"u": user.id, "v": version, "e": round(expires, 3), "n": secrets.token_hex(8)}
    return str(_serializer(secret_key, kind).dumps(payload)), expires


def read(secret_key: str, token: str, kind: Kind) -> TokenClaims | None:
    """The claims of a genuine, unexpired token of this kind, else None."""
    if not token or len(token) > 1024:
        return None
    try:
        data = _serializer(secret_key, kind).loads(token)
        claims = TokenClaims(int(data["u"]), int(data["v"]), float(data["e"]), kind)
    except (BadSignature, KeyError, TypeError, ValueError):
        return None
    return claims if claims.expires_at > time.time() else None


def still_valid(claims: TokenClaims, user: User) -> bool:
    """The user is active and has not revoked tokens of this kind since it was issued."""
    version = user.session_version if claims.kind == "session" else user.token_version
    return bool(user.is_active) and version == claims.version


def csrf_for(secret_key: str, session_token: str) -> str:
    """The CSRF token bound to one session (so a planted cookie pair from elsewhere fails)."""
    mac = hmac.new(secret_key.encode(), b"csrf:" + session_token.encode(), hashlib.sha256)
    return mac.hexdigest()[:40]


def same(a: str, b: str) -> bool:
    return hmac.compare_digest(a.encode(), b.encode())
