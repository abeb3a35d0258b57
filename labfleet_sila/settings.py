"""Settings of the SiLA 2 server, from `LABFLEET_SILA_*` environment variables.

A process apart from the RRC (as the robot agent is), so it has settings of its own; it
needs the RRC's URL and an API key, nothing of the server's configuration.
"""

from __future__ import annotations

from pathlib import Path
from uuid import UUID

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class SilaSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="LABFLEET_SILA_")

    rrc_url: str = Field(
        "http://127.0.0.1:8000", pattern=r"^https?://", description="the LabFleet server"
    )
    # The API key (operator role) this server submits with: LABFLEET_SILA_API_KEY, or a
    # file only its user can read; never a command-line argument (`ps` shows those).
    api_key: str = ""
    api_key_file: Path | None = None
    host: str = Field("127.0.0.1", description="address the SiLA 2 (gRPC) server binds")
    port: int = Field(50052, ge=1, le=65535)
    # TLS (the SiLA 2 default): a certificate and key of the site's CA, or, when neither is
    # given, a self-signed certificate made at start and written to `generated_cert_file`
    # for the clients to trust. `insecure` serves plain gRPC: localhost and tests only.
    insecure: bool = False
    tls_cert_file: Path | None = None
    tls_key_file: Path | None = None
    generated_cert_file: Path = Path("./var/sila-server-cert.pem")
    # SiLA Server Discovery (mDNS/zeroconf) announces the server on the lab network;
    # off unless asked for, so that nothing leaves the machine unasked.
    discovery: bool = False
    server_name: str = Field("LabFleet", min_length=1, max_length=255)
    server_uuid: UUID | None = Field(None, description="default: a new one at each start")

    # Following a job: GET /jobs/{id} this often while a Transport runs.
    poll_interval_s: float = Field(1.0, gt=0)
    robots_poll_interval_s: float = Field(2.0, gt=0, description="while Robots is subscribed")
    request_timeout_s: float = Field(10.0, gt=0, description="one REST call")
    # How long the RRC may be unreachable (or answer 503) before a call is given up with
    # FleetUnreachable; a job already submitted goes on in the fleet meanwhile.
    patience_s: float = Field(60.0, gt=0)
    max_transports: int = Field(200, ge=1, description="Transport commands followed at once")
    # A finished Transport's result stays readable by its execution UUID this long.
    result_lifetime_s: float = Field(3600.0, gt=0)


def read_api_key(settings: SilaSettings) -> str:
    """The API key: `api_key`, else the first line of `api_key_file`; raises `ValueError`
    naming what is missing or unreadable."""
    if settings.api_key:
        return settings.api_key
    if settings.api_key_file is None:
        raise ValueError("no API key: set LABFLEET_SILA_API_KEY or pass --api-key-file FILE")
    try:
        key = settings.api_key_file.read_text().strip()
    except OSError as exc:
        raise ValueError(f"cannot read the API key file {settings.api_key_file}: {exc}") from None
    if not key:
        raise ValueError(f"the API key file {settings.api_key_file} is empty")
    return key
