"""Settings of the robot agent (MFS), from `LABFLEET_AGENT_*` environment variables."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class AgentSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="LABFLEET_AGENT_")

    robot_id: str = Field("1A", min_length=1, max_length=32)
    # The RRC's robot websocket; with failover, every server's, comma-separated (tried in turn).
    server_url: str = "ws://127.0.0.1:8000/api/v1/robots/ws"
    # The robot's token: LABFLEET_AGENT_TOKEN, or a file (LABFLEET_AGENT_TOKEN_FILE,
    # `--token-file`) only the agent's user can read; never a command-line argument,
    # which every user of the machine sees in `ps`.
    token: str = ""
    token_file: Path | None = None
    rmc_host: str = "127.0.0.1"
    rmc_port: int = 9100
    # The StarGazer on a serial port of the robot's PC (docs/rmc-protocol.md, "StarGazer on
    # a serial port"); unset, its lines come from the RMC (`SGM`), as from the simulator.
    stargazer_port: str | None = Field(
        None, description="serial device of the StarGazer, e.g. /dev/ttyUSB0"
    )
    stargazer_baud: int = Field(9600, gt=0, description="the sensor ships at 9600 8N1")
    stargazer_wait_s: float = Field(
        1.0, gt=0, description="longest wait for the next line (the sensor sends ~10 a second)"
    )
    stargazer_silence_s: float = Field(
        2.0, gt=0, description="no line for this long on an open port: reported `silent`"
    )
    stargazer_reopen_max_s: float = Field(
        5.0, gt=0, description="longest pause between tries to reopen a lost port"
    )
    charger: str | None = Field(None, description="home charger station id")
    controllers: dict[str, str] = Field(
        default_factory=dict,
        description="elevator/door id -> host:port of its controller, overriding the map",
    )

    state_interval_s: float = Field(0.5, gt=0, description="real seconds between state reports")
    reconnect_max_s: float = Field(10.0, gt=0)
    drive_speed: float = Field(0.5, gt=0, description="m/s")
    waypoint_tolerance_m: float = Field(0.12, gt=0)
    station_tolerance_m: float = Field(0.015, gt=0)
    heading_tolerance_deg: float = Field(2.0, gt=0)
    max_step_m: float = Field(1.0, gt=0, description="longest MOVE between two pose checks")
    readings_per_fix: int = Field(3, ge=1, description="StarGazer readings averaged at a station")
    # Battery needed, in percent per metre driven plus a reserve, for the leg check (issue 4).
    battery_per_metre: float = Field(0.05, ge=0)
    battery_reserve_percent: float = Field(10.0, ge=0)
    charge_check_s: float = Field(30.0, gt=0, description="robot-clock seconds between checks")
    # Unknown landmark IDs (paper 3.2): the landmarks within this of the route are the plan
    # an unknown ID is resolved by; a candidate must give a pose this close to dead reckoning.
    landmark_view_m: float = Field(1.25, gt=0, description="StarGazer view radius, metres")
    inference_gate_m: float = Field(0.6, gt=0)
    # Automatic doors on the route (paper 2: the MFS controls them): opened from this far
    # ahead, waited for `door_open_timeout_s` robot-clock seconds per try, `door_tries` times.
    door_lookahead_m: float = Field(1.5, gt=0, description="metres before the door")
    door_open_timeout_s: float = Field(10.0, gt=0)
    door_tries: int = Field(3, ge=1)
    # Docking on the charger (paper 4, Fig. 12 n-o): approach point in front of the charger,
    # rotate, reverse onto it with StarGazer corrections, then wait for charging current.
    dock_approach_m: float = Field(0.6, gt=0, description="approach point before the charger")
    dock_tolerance_m: float = Field(0.02, gt=0)
    dock_current_wait_s: float = Field(5.0, gt=0, description="robot-clock seconds")
    dock_tries: int = Field(2, ge=1)
    # Robot-assisted survey (maps.refine): an offset between two landmarks is kept when the
    # robot drove at most this far between their fixes (odometry drifts with distance).
    survey_max_odometry_m: float = Field(1.2, ge=0)
    # Depth (paper 4, Fig. 18c: depth works from 50 cm): nearer XYZ are refused.
    depth_min_m: float = Field(0.5, gt=0)

    @field_validator("server_url")
    @classmethod
    def _server_urls(cls, value: str) -> str:
        urls = [url.strip() for url in value.split(",")]
        bad = [url for url in urls if not url.startswith(("ws://", "wss://"))]
        if bad:
            raise ValueError(f"a server URL must start with ws:// or wss://, got {bad[0]!r}")
        return ",".join(urls)

    @property
    def server_urls(self) -> list[str]:
        """The servers to connect to, in the order they are tried."""
        return self.server_url.split(",")


def read_token(settings: AgentSettings) -> str:
    """The robot's token: `token`, else the first line of `token_file`; raises
    `ValueError` naming what is missing or unreadable."""
    if settings.token:
        return settings.token
    if settings.token_file is None:
        raise ValueError("no robot token: set LABFLEET_AGENT_TOKEN or pass --token-file FILE")
    try:
        token = settings.token_file.read_text().strip()
    except OSError as exc:
        raise ValueError(f"cannot read the robot token file {settings.token_file}: {exc}") from None
    if not token:
        raise ValueError(f"the robot token file {settings.token_file} is empty")
    return token


def controller_address(
    settings: AgentSettings, element_id: str, map_address: str | None
) -> tuple[str, int] | None:
    """Where the controller of an elevator or door listens: this site's override, else the map."""
    address = settings.controllers.get(element_id) or map_address
    if not address:
        return None
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit() or int(port) == 0:
        return None  # a placeholder address in the map: no controller to talk to
    return host, int(port)
