"""Request and response bodies of the auth and user routes."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field

from backend.accounts.models import Role

Username = Field(min_length=1, max_length=80)
Password = Field(min_length=1, max_length=1024)


class LoginIn(BaseModel):
    username: str = Username
    password: str = Password


class UserOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    username: str
    role: Role


class PermissionTable(BaseModel):
    """The roles that may use each part of the product (admins may use everything).

    Computed from the API's route policy (`backend.api.security.permission_table`), so the
    frontend's navigation and "you need the X role" pages never disagree with what the API
    allows; the frontend's `Permission` type is generated from these field names."""

    view: list[Role]  # dashboards and analytics
    sessions: list[Role]  # the session list and pages (uploaders: their own)
    export: list[Role]  # CSV / Parquet exports
    upload: list[Role]  # uploading session videos
    setup: list[Role]  # creating stores, plans, zones, onboarding


class MeOut(UserOut):
    permissions: PermissionTable


class LoginOut(BaseModel):
    user: MeOut
    csrf_token: str


class TokenIn(BaseModel):
    username: str | None = Field(None, min_length=1, max_length=80, description="default: you")
    days: float | None = Field(None, gt=0, le=3650, description="default: settings.token_days")


class TokenOut(BaseModel):
    token: str
    token_type: str = "bearer"
    user: UserOut
    expires_at: datetime


class UserDetail(UserOut):
    is_active: bool
    created_at: datetime
    last_login_at: datetime | None


class UserCreate(BaseModel):
    username: str = Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9][A-Za-z0-9._@-]*$")
    password: str = Field(min_length=8, max_length=1024)
    role: Role


class UserPatch(BaseModel):
    role: Role | None = None
    is_active: bool | None = None
    password: str | None = Field(None, min_length=8, max_length=1024)
