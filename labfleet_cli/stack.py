"""Start and stop the whole system as real processes: server, simulator, agents.

`labfleet demo` and the integration tests both use this, so the demo is what is tested.
Every process is a `labfleet` subprocess on real sockets; logs go to files in `run_dir`.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

LABFLEET = [sys.executable, "-m", "labfleet_cli.main"]
SILA_KEY_NAME = "sila"  # the API key the SiLA 2 server of `start_sila` submits with


def free_ports(count: int) -> list[int]:
    """`count` different TCP ports free on 127.0.0.1 just now.

    All are held open until every one is drawn: a port drawn and closed may be handed out
    again at once, and the server and its live view on one port fail to start.
    """
    with contextlib.ExitStack() as held:
        sockets = [held.enter_context(socket.socket()) for _ in range(count)]
        for s in sockets:
            s.bind(("127.0.0.1", 0))
        return [int(s.getsockname()[1]) for s in sockets]


class ApiError(RuntimeError):
    def __init__(self, status: int, body: Any) -> None:
        super().__init__(f"HTTP {status}: {body}")
        self.status = status
        self.body = body


@dataclass
class SimRobot:
    robot_id: str
    port: int
    charger: str


@dataclass
class Stack:
    """A running LabFleet system; use as a context manager so everything is stopped."""

    run_dir: Path
    port: int = 0
    live_view_port: int = 0
    admin_password: str = "stack-first-start-pass"
    map_file: Path | None = None
    # Any SQLAlchemy URL for the server; default a SQLite file in `run_dir`.
    database_url: str | None = None
    env: dict[str, str] = field(default_factory=dict)
    processes: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    sim_robots: dict[str, SimRobot] = field(default_factory=dict)
    sim_controllers: dict[str, int] = field(default_factory=dict)  # elevator/door id -> port
    # Simulated VDA 5050 vehicles by serial: charger, start, floor, control_port, manufacturer.
    sim_vehicles: dict[str, dict[str, Any]] = field(default_factory=dict)
    robot_tokens: dict[str, str] = field(default_factory=dict)
    # Servers by process name -> (port, live view port); "server" is on `port`. Failover
    # tests start another on the same database; agents get every server's URL.
    servers: dict[str, tuple[int, int]] = field(default_factory=dict)
    sila_port: int = 0  # the SiLA 2 server's, once started
    _admin_token: str | None = None

    def __post_init__(self) -> None:
        # The server's data folder: its database, secret key and logs are private.
        self.run_dir.mkdir(mode=0o700, parents=True, exist_ok=True)
        self.run_dir.chmod(0o700)
        spare = iter(free_ports(2))
        self.port = self.port or next(spare)
        self.live_view_port = self.live_view_port or next(spare)

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def robot_ws_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/api/v1/robots/ws"

    @property
    def robot_ws_urls(self) -> str:
        """Every started server's robot websocket, comma-separated (the agent's --server)."""
        ports = [port for port, _ in self.servers.values()] or [self.port]
        return ",".join(f"ws://127.0.0.1:{port}/api/v1/robots/ws" for port in ports)

    def use(self, name: str) -> None:
        """Make REST calls (`api`, `base_url`) go to server `name` from now on."""
        self.port = self.servers[name][0]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()

    # ------------------------------------------------------------- processes

    def _spawn(
        self,
        name: str,
        args: list[str],
        env: dict[str, str] | None = None,
        stdout_pipe: bool = False,
    ) -> subprocess.Popen[bytes]:
        fd = os.open(self.run_dir / f"{name}.log", os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
        log = os.fdopen(fd, "ab")  # lives with the process
        full_env = {**os.environ, **self.env, **(env or {})}
        proc = subprocess.Popen(
            LABFLEET + args,
            stdout=subprocess.PIPE if stdout_pipe else log,
            stderr=log,
            env=full_env,
            cwd=self.run_dir,
            start_new_session=True,
        )
        self.processes[name] = proc
        return proc

    def _ports_of(self, name: str) -> tuple[int, int]:
        if name not in self.servers:
            first = name == "server"
            ports = (self.port, self.live_view_port) if first else tuple(free_ports(2))
            self.servers[name] = (ports[0], ports[1])
        return self.servers[name]

    def server_env(self, name: str = "server") -> dict[str, str]:
        return {
            "LABFLEET_DATABASE_URL": self.database_url
            or f"sqlite:///{self.run_dir / 'labfleet.db'}",
            "LABFLEET_ADMIN_PASSWORD": self.admin_password,
            "LABFLEET_LIVE_VIEW_PORT": str(self._ports_of(name)[1]),
            "LABFLEET_DATA_DIR": str(self.run_dir),  # one secret key: tokens work on each
            **({"LABFLEET_MAP_FILE": str(self.map_file)} if self.map_file else {}),
        }

    def start_server(self, timeout: float = 60.0, name: str = "server", status: str = "ok") -> None:
        """Start server process `name` and wait until its health says `status` (a second
        server on a PostgreSQL database starts as a `standby`)."""
        port = self._ports_of(name)[0]
        self._spawn(
            name, ["serve", "--host", "127.0.0.1", "--port", str(port)], env=self.server_env(name)
        )
        self.wait_healthy(timeout, name, status)

    def health(self, name: str = "server") -> dict[str, Any]:
        """Server `name`'s /health answer, a standby's 503 included (OSError: unreachable)."""
        url = f"http://127.0.0.1:{self._ports_of(name)[0]}/api/v1/health"
        try:
            with urllib.request.urlopen(url, timeout=5) as response:
                return dict(json.loads(response.read()))
        except urllib.error.HTTPError as exc:
            return dict(json.loads(exc.read()))

    def wait_healthy(self, timeout: float = 60.0, name: str = "server", status: str = "ok") -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            proc = self.processes.get(name)
            if proc and proc.poll() is not None:
                raise RuntimeError(f"{name} exited with {proc.returncode}; see {self.run_dir}")
            with contextlib.suppress(OSError, ValueError):
                if self.health(name).get("status") == status:
                    return
            time.sleep(0.2)
        raise TimeoutError(f"{name} not {status} after {timeout} s; see {self.run_dir}")

    def kill(self, name: str, sig: int = signal.SIGTERM, timeout: float = 10.0) -> None:
        proc = self.processes.pop(name, None)
        if proc is None or proc.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)

    def stop_all(self) -> None:
        for name in [n for n in self.processes if n.startswith("agent-")]:
            self.kill(name)
        for name in list(self.processes):
            self.kill(name)

    def start_sim(
        self,
        robots: list[str],
        speed: float = 20.0,
        batteries: list[float] | None = None,
        extra: list[str] | None = None,
        timeout: float = 30.0,
    ) -> None:
        args = [
            "sim",
            "--robots",
            ",".join(robots),
            "--speed",
            str(speed),
            "--host",
            "127.0.0.1",
            "--port-base",
            "0",
            "--seed",
            "1",
        ]
        if self.map_file:
            args += ["--map", str(self.map_file)]
        if batteries:
            args += ["--batteries", ",".join(str(b) for b in batteries)]
        proc = self._spawn("sim", args + (extra or []), stdout_pipe=True)
        assert proc.stdout is not None
        deadline = time.monotonic() + timeout
        line = b""
        while time.monotonic() < deadline and not line:
            line = proc.stdout.readline()
            if proc.poll() is not None:
                raise RuntimeError(f"simulator exited with {proc.returncode}; see {self.run_dir}")
        info = json.loads(line)
        self.sim_robots = {
            rid: SimRobot(rid, r["port"], r["charger"]) for rid, r in info["robots"].items()
        }
        self.sim_controllers = {
            element_id: spec["port"]
            for group in ("elevators", "doors")
            for element_id, spec in info.get(group, {}).items()
            if spec.get("port")
        }
        self.sim_vehicles = dict(info.get("vda5050", {}))

    def controllers_env(self) -> dict[str, str]:
        """LABFLEET_VDA5050_CONTROLLERS for the server: the simulator's controller ports."""
        ports = {cid: f"127.0.0.1:{port}" for cid, port in self.sim_controllers.items()}
        return {"LABFLEET_VDA5050_CONTROLLERS": json.dumps(ports)}

    def add_vda5050_vehicle(self, serial: str, robot_id: str | None = None) -> dict[str, Any]:
        """Register simulated VDA 5050 vehicle `serial` as a robot (kind vda5050)."""
        vehicle = self.sim_vehicles[serial]
        body = {
            "id": robot_id or serial,
            "name": f"VDA 5050 vehicle {serial}",
            "charger": vehicle["charger"],
            "vda5050": {
                "manufacturer": vehicle["manufacturer"],
                "serial_number": serial,
                "interface_name": vehicle["interface"],
            },
        }
        return dict(self.api("POST", "/robots", body, token=self.admin_token())["robot"])

    def watch_sim_controllers(self) -> None:
        """Servers started from now on ask the simulator's elevator controllers (the elevator
        panel's car floor, door and health) where it has them listen; start_sim first."""
        addresses = {cid: f"127.0.0.1:{port}" for cid, port in self.sim_controllers.items()}
        self.env["LABFLEET_ELEVATOR_CONTROLLERS"] = json.dumps(addresses)

    def add_robot(self, robot_id: str, charger: str | None = None) -> str:
        """Register the robot with the server (admin) and keep its token."""
        body = {"id": robot_id, "name": f"Robot {robot_id}", "charger": charger}
        answer = self.api("POST", "/robots", body, token=self.admin_token())
        self.robot_tokens[robot_id] = answer["token"]
        return str(answer["token"])

    def start_agent(self, robot_id: str, extra: list[str] | None = None) -> None:
        """Run the agent of simulated robot `robot_id` (registered first if needed), with
        `extra` options; its token is in its environment, never on its command line (`ps`
        shows those)."""
        robot = self.sim_robots[robot_id]
        token = self.robot_tokens.get(robot_id) or self.add_robot(robot_id, robot.charger)
        self._spawn(
            f"agent-{robot_id}",
            [
                "agent",
                "--robot-id",
                robot_id,
                "--server",
                self.robot_ws_urls,
                "--rmc",
                f"127.0.0.1:{robot.port}",
                "--charger",
                robot.charger,
                *[
                    f"--controller={cid}=127.0.0.1:{port}"
                    for cid, port in self.sim_controllers.items()
                ],
                *(extra or []),
            ],
            env={"LABFLEET_AGENT_STATE_INTERVAL_S": "0.2", "LABFLEET_AGENT_TOKEN": token},
        )

    def start_fleet(
        self,
        robots: list[str],
        speed: float = 20.0,
        batteries: list[float] | None = None,
        sim_extra: list[str] | None = None,
    ) -> None:
        """Server, simulator and one agent per robot."""
        if "server" not in self.processes:
            self.start_server()
        self.start_sim(robots, speed, batteries, sim_extra)
        for robot_id in robots:
            self.start_agent(robot_id)

    def start_sila(self, port: int = 0, timeout: float = 60.0) -> int:
        """Run the SiLA 2 server (`labfleet sila`) in front of the server, with an API key
        of its own, plain gRPC on 127.0.0.1 (this machine only); returns its port once
        it accepts connections. The key of an earlier start (a demo's folder is kept) is
        revoked: one key, of the SiLA server running now."""
        for earlier in self.api("GET", "/api-keys"):
            if earlier["name"] == SILA_KEY_NAME and not earlier["revoked_at"]:
                self.api("DELETE", f"/api-keys/{earlier['id']}")
        key = self.api("POST", "/api-keys", {"name": SILA_KEY_NAME})["key"]
        self.sila_port = port or free_ports(1)[0]
        args = ["sila", "--rrc", self.base_url, "--host", "127.0.0.1"]
        args += ["--port", str(self.sila_port), "--insecure"]
        self._spawn("sila", args, env={"LABFLEET_SILA_API_KEY": key})
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.processes["sila"].poll() is not None:
                raise RuntimeError(f"the SiLA server exited; see {self.run_dir}/sila.log")
            with (
                contextlib.suppress(OSError),
                socket.create_connection(("127.0.0.1", self.sila_port), timeout=1),
            ):
                return self.sila_port
            time.sleep(0.2)
        raise TimeoutError(f"the SiLA server did not listen within {timeout} s; see {self.run_dir}")

    # ------------------------------------------------------------- REST

    def admin_token(self) -> str:
        if self._admin_token is None:
            self._admin_token = self.login("admin", self.admin_password)
        return self._admin_token

    def login(self, username: str, password: str) -> str:
        answer = self.api(
            "POST", "/auth/token", {"username": username, "password": password}, auth=False
        )
        return str(answer["access_token"])

    def api(
        self,
        method: str,
        path: str,
        body: Any = None,
        token: str | None = None,
        auth: bool = True,
        headers: dict[str, str] | None = None,
    ) -> Any:
        """Call the REST API; returns the decoded JSON, raises ApiError on 4xx/5xx."""
        data = json.dumps(body).encode() if body is not None else None
        request = urllib.request.Request(self.base_url + "/api/v1" + path, data=data, method=method)
        request.add_header("Content-Type", "application/json")
        for k, v in (headers or {}).items():
            request.add_header(k, v)
        if auth:
            request.add_header("Authorization", f"Bearer {token or self.admin_token()}")
        try:
            with urllib.request.urlopen(request, timeout=30) as response:
                raw = response.read()
        except urllib.error.HTTPError as exc:
            raw = exc.read()
            try:
                detail = json.loads(raw)
            except ValueError:
                detail = raw.decode(errors="replace")
            raise ApiError(exc.code, detail) from None
        return json.loads(raw) if raw else None

    def wait_for(self, predicate: Any, timeout: float = 60.0, interval: float = 0.2) -> Any:
        """Poll `predicate()` until it returns something truthy; return that."""
        deadline = time.monotonic() + timeout
        last: Any = None
        while time.monotonic() < deadline:
            last = predicate()
            if last:
                return last
            time.sleep(interval)
        raise TimeoutError(f"condition not met within {timeout} s (last: {last!r})")
