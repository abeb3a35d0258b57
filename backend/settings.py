"""Server settings: one `Settings` class, read from `LABFLEET_*` environment variables."""

from __future__ import annotations

import secrets
from pathlib import Path
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from maps.io import default_building_path

Environment = Literal["development", "test", "production"]
# Secrets that must never be used outside development.
KNOWN_DEFAULT_SECRETS = frozenset({"", "changeme", "change-me", "secret", "labfleet"})


class Settings(BaseSettings):
    """Everything the RRC server can be configured with (env prefix `LABFLEET_`)."""

    model_config = SettingsConfigDict(env_prefix="LABFLEET_", extra="ignore")

    environment: Environment = "development"
    database_url: str = "sqlite:///./var/labfleet.db"
    # Connection pool of a server database (PostgreSQL); SQLite ignores these.
    database_pool_size: int = 5
    database_max_overflow: int = 10
    data_dir: Path = Field(Path("./var"), description="where a generated secret key is kept")
    secret_key: str | None = None
    admin_password: str | None = None
    map_file: Path = Field(default_factory=default_building_path)  # the sample building
    # The built web app; by default the checkout's, wherever the server is started from.
    frontend_dir: Path = Field(
        default_factory=lambda: Path(__file__).resolve().parents[1] / "frontend" / "dist"
    )
    host: str = "127.0.0.1"
    port: int = 8000
    token_ttl_s: int = 12 * 3600
    min_battery_percent: float = 20.0
    robot_disconnect_timeout_s: float = 30.0
    lease_timeout_s: float = 300.0
    state_flush_interval_s: float = 1.0
    dispatch_interval_s: float = 2.0
    live_view_enabled: bool = True
    live_view_host: str = "127.0.0.1"
    live_view_port: int = 8080  # 0 = pick a free port

    def resolved_secret_key(self) -> str:
        """The HMAC key for tokens.

        A configured key is used as is, but a well-known default is refused outside
        development. Without one, a random key is generated into `data_dir` at first start
        and reused afterwards, so tokens survive a restart.
        """
        if self.secret_key is not None:
            if self.secret_key in KNOWN_DEFAULT_SECRETS and self.environment != "development":
                raise ValueError(
                    "LABFLEET_SECRET_KEY is a default value; set a real secret outside development"
                )
            return self.secret_key
        path = self.data_dir / "secret_key"
        if path.exists():
            return path.read_text().strip()
        path.parent.mkdir(parents=True, exist_ok=True)
        key = secrets.token_urlsafe(48)
        path.write_text(key)
        path.chmod(0o600)
        return key
