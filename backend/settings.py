"""Server settings: one `Settings` class, read from `LABFLEET_*` environment variables."""

from __future__ import annotations

import secrets
from dataclasses import replace
from pathlib import Path
from typing import Literal
from urllib.parse import urlsplit

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from backend.data_dir import write_private
from maps.io import default_building_path
from maps.limits import Limits

Environment = Literal["development", "test", "production"]
# Secrets that must never be used outside development.
KNOWN_DEFAULT_SECRETS = frozenset({"", "changeme", "change-me", "secret", "labfleet"})


class Settings(BaseSettings):
    """Everything the RRC server can be configured with (env prefix `LABFLEET_`)."""

    model_config = SettingsConfigDict(env_prefix="LABFLEET_", extra="ignore")

    environment: Environment = "development"
    database_url: str = "sqlite:///./var/labfleet.db"
    # SQLite's PRAGMA synchronous: FULL syncs each commit (no acknowledged job lost on power
    # loss); NORMAL is faster and may lose the last commits (docs/security.md).
    sqlite_synchronous: Literal["FULL", "NORMAL", "EXTRA"] = "FULL"
    # Connection pool of the server's database (default: one per worker thread, and two).
    database_pool_size: int | None = Field(None, ge=1)
    database_max_overflow: int = Field(4, ge=0)
    # Failover (backend/failover.py): servers on one PostgreSQL database, one active.
    failover_poll_s: float = Field(1.0, gt=0, description="a standby asks for the lock this often")
    failover_check_s: float = Field(
        1.0, gt=0, description="the active confirms its lock this often (exits if it cannot)"
    )
    data_dir: Path = Field(Path("./var"), description="where a generated secret key is kept")
    secret_key: str | None = None
    admin_password: str | None = None
    map_file: Path = Field(default_factory=default_building_path)  # the sample building
    # The built web app; by default the checkout's, wherever the server is started from.
    frontend_dir: Path = Field(
        default_factory=lambda: Path(__file__).resolve().parents[1] / "frontend" / "dist"
    )
    # Origins whose pages may open our websockets besides the server's own (a proxy that
    # rewrites Host), e.g. ["https://labfleet.lab.example"]; JSON list in the environment.
    allowed_origins: list[str] = Field(default_factory=list)
    host: str = "127.0.0.1"
    port: int = 8000
    # A login: access tokens live minutes (a stolen one soon expires), the session and its
    # rotating refresh token hours; logout ends both at once.
    token_ttl_s: int = Field(15 * 60, gt=0, description="access token lifetime")
    session_ttl_s: int = Field(12 * 3600, gt=0, description="a login, refreshed or not")
    min_battery_percent: float = 20.0
    robot_disconnect_timeout_s: float = 30.0
    # Agents report state every 0.5 s; a robot silent this long is taken as gone (a frozen
    # agent or a cut link closes no TCP connection, and keepalives take ~35 s to notice).
    robot_heartbeat_timeout_s: float = Field(5.0, gt=0, description="silence = disconnected")
    # A lease is never taken from a robot that may be in the car; held this long, it raises
    # an alert (an operator releases it once the car is empty).
    lease_timeout_s: float = 300.0
    # The elevator panel asks each car's controller for floor and door this often; an entry
    # here (elevator id -> host:port) overrides the map's address, as the agents' does.
    elevator_watch_interval_s: float = Field(2.0, gt=0)
    elevator_watch_timeout_s: float = Field(2.0, gt=0, description="a controller's answer")
    elevator_controllers: dict[str, str] = Field(default_factory=dict)
    # Robots' soft state (pose, battery, phase) on disk is only what a restarted server
    # shows until each robot reports again: written every 5 s (1,000 rows a second at 1 s
    # took the writer a fifth of the process's time at 1,000 robots).
    state_flush_interval_s: float = Field(
        5.0, gt=0, description="robots' reported state is written this often"
    )
    dispatch_interval_s: float = 2.0
    # Small batches, often: at 1,000 robots a 40 ms frame (20 ms gateway tick) made the
    # loop's longest steps, and the latency tail, twice as long (docs/performance.md).
    events_interval_s: float = Field(0.02, gt=0, description="events stream frame interval")
    # Robot websockets served by processes of their own (backend.gateway; `labfleet serve`
    # only): 0 = on the server's event loop. A gateway sends each robot's newest state to
    # the hub once per tick. One gateway serves 1,000 robots at 10 Hz on a third of a core.
    robot_gateway_processes: int = Field(
        1, ge=0, le=8, description="processes serving robot websockets; 0 = in the server"
    )
    robot_gateway_tick_s: float = Field(
        0.01, gt=0, le=1, description="a gateway sends robot states this often"
    )
    hub_inbox_size: int = Field(10_000, ge=100, description="commands waiting for the hub")
    hub_call_timeout_s: float = Field(10.0, gt=0, description="REST waits this long (503)")
    drop_station: str | None = Field(
        None, description="where robots put plates of failed jobs (default: the job's source)"
    )
    worker_threads: int = Field(16, ge=2, description="threads for blocking request work")
    access_log: bool = Field(False, description="a line per request (costs ~10 % under load)")
    live_view_enabled: bool = True
    live_view_host: str = "127.0.0.1"
    live_view_port: int = 8080  # 0 = pick a free port
    live_view_rate_hz: float = Field(5.0, gt=0, le=30, description="live view redraws per second")
    # Slow and piled-up clients (backend.connections, backend.middleware; `labfleet serve`).
    header_timeout_s: float = Field(10.0, gt=0, description="to send each request head")
    body_timeout_s: float = Field(60.0, gt=0, description="to send a whole request body")
    keep_alive_timeout_s: float = Field(5.0, gt=0, description="idle between two requests")
    max_connections_per_address: int = Field(64, ge=0, description="HTTP, per IP; 0 = any")
    max_connections: int = Field(2000, ge=0, description="HTTP in all; 0 = any")
    max_concurrent_requests: int = Field(
        8, ge=0, description="HTTP requests worked on at once, the rest queue; 0 = any"
    )
    request_queue_wait_s: float = Field(15.0, gt=0, description="a queued request's wait (503)")
    trusted_proxies: list[str] = Field(
        ["127.0.0.1", "::1"],
        description="proxies speaking for many clients: their X-Forwarded-For is believed and "
        "they are never capped per address or refused at the door",
    )
    # Failed credentials from one address within a minute before it is refused at the door
    # for a while (backend.api.throttle.Offenders); 0 = never.
    offender_failures: int = Field(50, ge=0, description="per address and minute; 0 = off")
    max_body_bytes: int = Field(6 * 1024 * 1024, gt=0, description="413 above")
    max_json_depth: int = Field(64, gt=0, description="nesting of a JSON body; 422 above")
    # Responses (JSON, the web app's files) are gzipped for clients that accept it; smaller
    # ones are not worth the CPU. 0 turns compression off.
    gzip_min_bytes: int = Field(
        1024, ge=0, description="gzip responses of at least this many bytes; 0: never"
    )
    # Webhooks to LIMS (backend.webhooks): receivers on private networks are refused unless
    # allowed (a LIMS inside the lab's network; tests run receivers on 127.0.0.1).
    webhook_allow_private: bool = Field(
        False, description="allow webhook URLs on loopback, private and link-local addresses"
    )
    webhook_timeout_s: float = Field(10.0, gt=0, description="one delivery attempt, in all")
    webhook_max_response_bytes: int = Field(
        64 * 1024, gt=0, description="a receiver's answer is read up to this; more fails"
    )
    webhook_retry_base_s: float = Field(5.0, gt=0, description="first retry delay, doubling")
    webhook_retry_max_s: float = Field(3600.0, gt=0, description="longest retry delay")
    webhook_retry_window_s: float = Field(
        25 * 3600.0, gt=0, description="a message is retried this long before it is given up"
    )
    webhook_failing_after: int = Field(
        10, ge=1, description="failed attempts in a row that mark a subscription failing"
    )
    webhook_concurrency: int = Field(16, ge=1, description="deliveries in flight at once")
    webhook_max_attempts_per_s: float = Field(
        50.0, gt=0, description="delivery attempts a second at most (the fleet's loop comes first)"
    )
    webhook_poll_s: float = Field(1.0, gt=0, description="the outbox is read this often")
    # Estimated times of arrival (backend.fleet.eta, docs/lims.md): re-estimated on every
    # change at most every `eta_min_gap_s`, else every `eta_interval_s` while jobs are open.
    eta_interval_s: float = Field(1.0, gt=0, description="re-estimate at least this often")
    eta_min_gap_s: float = Field(0.2, gt=0, description="and at most this often")
    eta_min_change_s: float = Field(
        30.0, ge=0, description="an ETA is republished (events, job.eta_changed) if it moves more"
    )
    eta_max_queued: int = Field(1000, ge=0, description="queued jobs estimated (the rest: null)")
    # Priors, model seconds, until the fleet's own phase durations are observed.
    eta_arm_s: float = Field(10.0, gt=0, description="a grasp or a place at a station")
    eta_docking_s: float = Field(20.0, gt=0, description="docking on the charger")
    eta_charge_percent_per_min: float = Field(
        1.0, gt=0, description="charging speed until observed on the chargers"
    )
    # The agents' leg check (issue 4): LABFLEET_AGENT_BATTERY_PER_METRE / _RESERVE_PERCENT.
    eta_battery_per_metre: float = Field(0.05, ge=0)
    eta_battery_reserve_percent: float = Field(10.0, ge=0)
    # VDA 5050 master control (backend/vda5050, docs/vda5050.md): runs when a broker is set.
    vda5050_broker_url: str | None = Field(
        None, description="mqtt://host[:port] of the broker the VDA 5050 vehicles use"
    )
    vda5050_interface: str = Field(
        "uagv", pattern=r"^[A-Za-z0-9._-]{1,64}$", description="interface name: topics' first level"
    )
    vda5050_max_message_bytes: int = Field(
        256 * 1024, gt=0, description="a larger incoming VDA 5050 message is counted and ignored"
    )
    # Element id (elevator, door) -> host:port of its controller, overriding the map's
    # `controller` (a JSON object in the environment), as the agent's --controller.
    vda5050_controllers: dict[str, str] = Field(default_factory=dict)
    vda5050_door_lookahead_m: float = Field(
        3.0, ge=0, description="a door is opened when the vehicle is this close to it"
    )
    vda5050_door_timeout_s: float = Field(30.0, gt=0, description="to see a door open, per try")
    vda5050_car_timeout_s: float = Field(
        180.0, gt=0, description="for the car to come, open, or carry the vehicle"
    )
    # Reading an uploaded map file or sheet (maps.limits; the other caps: LABFLEET_MAP_MAX_*).
    map_time_limit_s: float = Limits.time_limit_s
    map_memory_limit_mb: int = Limits.memory_limit_mb

    @field_validator("vda5050_broker_url")
    @classmethod
    def _mqtt_url(cls, url: str | None) -> str | None:
        if url:
            parsed = urlsplit(url)
            if parsed.scheme not in ("mqtt", "tcp") or not parsed.hostname:
                raise ValueError(f"{url!r}: expected mqtt://host[:port]")
            _ = parsed.port  # ValueError for a port that is not a number
        return url or None

    def map_limits(self) -> Limits:
        """The caps on one map file or sheet: `LABFLEET_MAP_*`, with this class's two fields."""
        return replace(
            Limits.from_env(),
            time_limit_s=self.map_time_limit_s,
            memory_limit_mb=self.map_memory_limit_mb,
        )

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
        key = secrets.token_urlsafe(48)
        write_private(path, key)
        return key
