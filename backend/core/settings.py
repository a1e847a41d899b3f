"""The one typed place for configuration (env vars prefixed EGOCART_, plus DATABASE_URL)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import AliasChoices, Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

REPO_ROOT = Path(__file__).resolve().parents[2]


class Settings(BaseSettings):
    """Runtime settings; every process (API, worker, CLI) reads the same ones."""

    model_config = SettingsConfigDict(
        env_prefix="EGOCART_", env_file=".env", extra="ignore", populate_by_name=True
    )

    environment: str = Field("development", description="development | production | test")
    data_dir: Path = Field(REPO_ROOT / "data", description="Root of videos, models, trajectories")
    database_url: str = Field(
        "",
        validation_alias=AliasChoices("DATABASE_URL", "EGOCART_DATABASE_URL"),
        description="SQLAlchemy URL of the metadata DB; empty means SQLite in data_dir",
    )
    analytics_path: Path | None = Field(
        None, description="DuckDB file; default data_dir/analytics.duckdb"
    )
    host: str = "127.0.0.1"
    port: int = 8000
    public_url: str = ""

    worker_concurrency: int = Field(1, ge=1, le=64)
    job_lease_seconds: float = Field(30.0, gt=0)
    job_heartbeat_seconds: float = Field(5.0, gt=0)
    job_max_attempts: int = Field(3, ge=1)
    job_backoff_seconds: float = Field(5.0, ge=0)
    job_timeout_seconds: float = Field(3600.0, gt=0)
    job_memory_limit_mb: int = Field(8192, ge=256)
    job_poll_seconds: float = Field(1.0, gt=0)
    # Job children fork from a pre-imported server (worker/forkserver.py); off: a fresh
    # interpreter per job.
    job_fork_server: bool = True
    # The fork server imports torch and the localize pipeline for the first localize job, so
    # later ones start with them loaded (worker/forkserver.py: PRELOAD_FOR_KIND); off: each
    # job imports them itself.
    job_preload: bool = True
    # Extra job kinds, "kind=module:function,..." (tests and plugins).
    job_handlers: str = ""

    upload_max_bytes: int = Field(4 * 1024**3, gt=0)
    upload_chunk_bytes: int = Field(1024 * 1024, gt=0)
    store_quota_bytes: int = Field(200 * 1024**3, gt=0)
    # Refuse shopper-video uploads up front for a store without an active localization model
    # (they could only fail after queueing); mapping videos are never refused for that.
    upload_requires_model: bool = True
    sample_fps: float = Field(3.0, gt=0, le=30)
    max_video_seconds: float = Field(4 * 3600.0, gt=0)
    max_video_pixels: int = Field(3840 * 2160, gt=0)
    keep_raw_videos_days: float = Field(0.0, ge=0, description="0: delete after success")

    secret_key: str = Field("dev-insecure-secret-change-me", min_length=16)
    session_hours: float = Field(12.0, gt=0, description="Login session lifetime")
    token_days: float = Field(90.0, gt=0, description="Default bearer token lifetime")
    cookie_secure: bool | None = Field(
        None, description="Secure cookies; None: when the request or public_url is https"
    )
    login_rate_per_minute: int = Field(5, ge=1, description="Login attempts per user and IP")
    ingest_poll_seconds: float = Field(1.0, gt=0)
    analytics_recycle_queries: int = Field(
        5000, ge=0, description="reopen DuckDB after this many cursors (frees its memory); 0: never"
    )
    fault_at: str = Field(
        "", description="Crash tests only: SIGKILL at this stage (see core/faults.py)"
    )
    scene_bind_host: str = Field(
        "127.0.0.1", description="Where 3D viewers listen (0.0.0.0 in containers)"
    )

    @field_validator("data_dir", mode="after")
    @classmethod
    def _absolute(cls, v: Path) -> Path:
        return v.expanduser().resolve()

    @property
    def sqlalchemy_url(self) -> str:
        """The metadata DB URL, SQLite under data_dir unless DATABASE_URL is set."""
        if self.database_url:
            url = self.database_url
            if url.startswith("postgresql://"):
                url = "postgresql+psycopg://" + url[len("postgresql://") :]
            return url
        return f"sqlite:///{self.data_dir / 'egocart.db'}"

    @property
    def duckdb_path(self) -> Path:
        return self.analytics_path or self.data_dir / "analytics.duckdb"

    @property
    def videos_dir(self) -> Path:
        return self.data_dir / "videos"

    @property
    def uploads_tmp_dir(self) -> Path:
        return self.data_dir / "tmp"

    @property
    def trajectories_dir(self) -> Path:
        return self.data_dir / "trajectories"

    @property
    def models_dir(self) -> Path:
        return self.data_dir / "models"

    @property
    def stores_dir(self) -> Path:
        return self.data_dir / "stores"

    @property
    def frames_dir(self) -> Path:
        return self.data_dir / "frames"

    def ensure_dirs(self) -> None:
        """Create the data folders this process writes to."""
        for d in (
            self.data_dir,
            self.videos_dir,
            self.uploads_tmp_dir,
            self.trajectories_dir,
            self.models_dir,
            self.stores_dir,
            self.frames_dir,
        ):
            d.mkdir(parents=True, exist_ok=True)

    def check_production(self) -> None:
        """Refuse placeholder secrets outside development."""
        if self.environment == "production" and self.secret_key.startswith("dev-insecure"):
            raise ValueError("EGOCART_SECRET_KEY must be set to a real secret in production")


@lru_cache
def get_settings() -> Settings:
    """Process-wide settings (cached; tests clear the cache)."""
    return Settings()
