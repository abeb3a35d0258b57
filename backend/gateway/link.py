"""The server's side of the robot gateways: start them, hand sockets over, feed the hub.

Each robot served by a gateway is, to the hub, what a robot of the in-process route is: a
`Connection` whose outbox the server drains (here into `SEND`/`CLOSE` frames), opened with
`hub.call(hub.robot_connected, conn, hello)`, fed with `hub.state_report` (newest wins) and
`hub.submit(hub.on_message, ...)`, and ended with `hub.submit(hub.robot_disconnected, conn)`.
The hub does not know which kind of session it talks to.

Per robot the hub hears its messages in the order the robot sent them: messages that come
while its hello is still being handled wait in the session's backlog.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
import sys
from collections.abc import Coroutine
from dataclasses import dataclass, field
from typing import Any

from pydantic import TypeAdapter, ValidationError

from backend.api.throttle import Offenders
from backend.fleet.hub import FleetHub, Overloaded
from backend.fleet.robots import Connection
from backend.gateway import rules, wire
from backend.gateway.process import GatewayConfig
from backend.security import sha256_hex
from backend.settings import Settings
from robot_agent import protocol as p

log = logging.getLogger(__name__)

STATE: TypeAdapter[p.State] = TypeAdapter(p.State)  # no union to pick from: cheaper
RESTART_DELAY_S = 1.0  # a gateway that died is started again after this
STOP_WAIT_S = 3.0
CLOSE_OVERLOADED = 1013


@dataclass(eq=False)
class GatewaySession:
    """One robot connection served by a gateway, from its hello on."""

    conn_id: int
    conn: Connection
    ready: bool = False  # robot_connected done and the backlog handed to the hub
    backlog: list[p.Message] = field(default_factory=list)
    pending_state: p.State | None = None
    opened: asyncio.Task[None] | None = None
    writer: asyncio.Task[None] | None = None


class GatewayProcess:
    """One gateway process and the robot sessions it serves."""

    def __init__(
        self, name: str, hub: FleetHub, offenders: Offenders, config: GatewayConfig
    ) -> None:
        self.name = name
        self.hub = hub
        self.offenders = offenders
        self.config = config
        self.sessions: dict[int, GatewaySession] = {}
        self.handover: socket.socket | None = None  # None while the process is not running
        self._authed: dict[int, tuple[str, str, str]] = {}  # conn -> robot, address, token hash
        self._process: asyncio.subprocess.Process | None = None
        self._writer: asyncio.StreamWriter | None = None
        self._task: asyncio.Task[None] | None = None
        self._stopping = False
        self._ready = asyncio.Event()
        self._tasks: set[asyncio.Task[None]] = set()  # authentications and closings

    def _spawn(self, work: Coroutine[Any, Any, None]) -> None:
        task = asyncio.get_running_loop().create_task(work)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def start(self) -> None:
        self._task = asyncio.create_task(self._run_forever(), name=self.name)
        await asyncio.wait_for(self._ready.wait(), 30)

    async def stop(self) -> None:
        self._stopping = True
        if self._writer is not None:
            self._writer.close()  # the process exits at EOF
        if self._process is not None:
            try:
                await asyncio.wait_for(self._process.wait(), STOP_WAIT_S)
            except TimeoutError:
                self._process.kill()
                await self._process.wait()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task

    def hand_over(self, fd: int, peer: str, head: bytes) -> bool:
        """Pass connection `fd` to this gateway; False if it cannot take it now."""
        if self.handover is None:
            return False
        try:
            wire.hand_over(self.handover, fd, peer, head)
        except OSError as exc:
            log.warning("%s did not take a robot connection: %s", self.name, exc)
            return False
        return True

    # ------------------------------------------------------------ the process

    async def _run_forever(self) -> None:
        while not self._stopping:
            try:
                await self._run_once()
            except Exception:
                log.exception("%s failed", self.name)
            self.handover = None
            await self._all_gone()
            if not self._stopping:
                log.error("%s stopped; starting it again", self.name)
                await asyncio.sleep(RESTART_DELAY_S)

    async def _run_once(self) -> None:
        data, data_child = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        handover, handover_child = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            self._process = await asyncio.create_subprocess_exec(
                sys.executable,
                "-m",
                "backend.gateway.process",
                str(data_child.fileno()),
                str(handover_child.fileno()),
                self.config.to_json(),
                pass_fds=(data_child.fileno(), handover_child.fileno()),
            )
        finally:
            data_child.close()
            handover_child.close()
        reader, self._writer = await asyncio.open_unix_connection(sock=data)
        handover.setblocking(False)
        self.handover = handover
        self._ready.set()
        log.info("%s started (pid %s)", self.name, self._process.pid)
        try:
            await self._read(reader)
        finally:
            self.handover = None
            handover.close()
            self._writer.close()
            with contextlib.suppress(ProcessLookupError):
                self._process.kill()
            await self._process.wait()

    def _send(self, data: bytes) -> None:
        if self._writer is not None and not self._writer.is_closing():
            self._writer.write(data)

    async def _read(self, reader: asyncio.StreamReader) -> None:
        loop = asyncio.get_running_loop()
        while True:
            try:
                kind, conn_id, body = await wire.read_frame(reader)
            except asyncio.IncompleteReadError:
                return
            if kind == wire.STATES:
                self._states(body, loop.time())
                await asyncio.sleep(0)  # a batch is hundreds of reports: others' turn now
            elif kind == wire.MESSAGE:
                await self._message(conn_id, body, loop.time())
            elif kind == wire.AUTH:
                token, _, address = body.partition(b"\0")
                self._spawn(self._authenticate(conn_id, token.decode(), address.decode()))
            elif kind == wire.HELLO:
                self._hello(conn_id, body)
            elif kind == wire.GONE:
                self._gone(conn_id)

    # ------------------------------------------------------------ sessions

    async def _authenticate(self, conn_id: int, token: str, address: str) -> None:
        robot_id = await self.hub.authenticate_robot(token or None)
        if robot_id is None:
            self.offenders.failed(address)
        else:
            self._authed[conn_id] = (robot_id, address, sha256_hex(token))
        self._send(wire.frame(wire.AUTHED, conn_id, (robot_id or "").encode()))

    def _hello(self, conn_id: int, raw: bytes) -> None:
        authed = self._authed.pop(conn_id, None)
        try:
            hello = p.parse_to_server(raw)
        except p.ProtocolError:
            hello = None
        if authed is None or not isinstance(hello, p.Hello):  # the gateway checked both
            self._send(wire.close_frame(conn_id, rules.CLOSE_FORBIDDEN, "no hello"))
            return
        robot_id, address, token_hash = authed
        conn = Connection(robot_id=robot_id, ip=address, token_hash=token_hash)
        session = GatewaySession(conn_id, conn)
        self.sessions[conn_id] = session
        session.writer = asyncio.create_task(self._write(session))
        session.opened = asyncio.create_task(self._open(session, hello))

    async def _open(self, session: GatewaySession, hello: p.Hello) -> None:
        try:
            await self.hub.call(self.hub.robot_connected, session.conn, hello)
        except Overloaded as exc:
            session.conn.close(CLOSE_OVERLOADED, str(exc)[:120])
            return
        while session.backlog:  # what it sent meanwhile, in order
            await self.hub.submit(self.hub.on_message, session.backlog.pop(0), session.conn)
        session.ready = True
        if session.pending_state is not None:
            self.hub.state_report(session.conn, session.pending_state)
            session.pending_state = None

    async def _write(self, session: GatewaySession) -> None:
        """Drain the connection's outbox into frames; `None` means close."""
        conn = session.conn
        while True:
            text = await conn.outbox.get()
            if text is None:
                self._send(wire.close_frame(session.conn_id, conn.close_code, conn.close_reason))
                return
            self._send(wire.frame(wire.SEND, session.conn_id, text.encode()))

    def _states(self, body: bytes, now: float) -> None:
        for conn_id, raw in wire.states_items(body):
            session = self.sessions.get(conn_id)
            if session is None:
                continue
            session.conn.last_heard = now
            if not raw:
                continue
            try:  # the gateway checked it; the hub needs the model
                state = STATE.validate_json(raw)
            except ValidationError:
                continue
            if session.ready:
                self.hub.state_report(session.conn, state)
            else:
                session.pending_state = state

    async def _message(self, conn_id: int, raw: bytes, now: float) -> None:
        session = self.sessions.get(conn_id)
        if session is None:
            return
        session.conn.last_heard = now
        try:
            message = p.parse_to_server(raw)
        except p.ProtocolError:
            return
        if session.ready:
            await self.hub.submit(self.hub.on_message, message, session.conn)
        else:
            session.backlog.append(message)

    def _gone(self, conn_id: int) -> None:
        self._authed.pop(conn_id, None)  # closed before its hello
        session = self.sessions.pop(conn_id, None)
        if session is not None:
            self._spawn(self._close_session(session))

    async def _close_session(self, session: GatewaySession) -> None:
        if session.opened is not None:
            with contextlib.suppress(BaseException):
                await session.opened
        if not self._stopping:  # else the hub has stopped (and said goodbye) already
            with contextlib.suppress(Exception):
                await self.hub.submit(self.hub.robot_disconnected, session.conn)
        session.conn.close()
        if session.writer is not None:
            session.writer.cancel()

    async def _all_gone(self) -> None:
        self._authed.clear()
        for conn_id in list(self.sessions):
            session = self.sessions.pop(conn_id)
            await self._close_session(session)


class RobotGateways:
    """The gateway processes of this server (`LABFLEET_ROBOT_GATEWAY_PROCESSES`)."""

    def __init__(self, hub: FleetHub, offenders: Offenders, settings: Settings) -> None:
        config = GatewayConfig(
            tick_s=settings.robot_gateway_tick_s,
            allowed_origins=list(settings.allowed_origins),
            trusted_proxies=list(settings.trusted_proxies),
        )
        self.processes = [
            GatewayProcess(f"robot-gateway-{n}", hub, offenders, config)
            for n in range(settings.robot_gateway_processes)
        ]
        self._next = 0

    async def start(self) -> None:
        await asyncio.gather(*(process.start() for process in self.processes))

    async def stop(self) -> None:
        await asyncio.gather(*(process.stop() for process in self.processes))

    def hand_over(self, fd: int, peer: str, head: bytes) -> bool:
        """Pass a robot connection to the next gateway that takes it (round robin);
        False when none does (the in-process route then serves it)."""
        for _ in self.processes:
            process = self.processes[self._next % len(self.processes)]
            self._next += 1
            if process.hand_over(fd, peer, head):
                return True
        return False

    def sessions(self) -> int:
        return sum(len(process.sessions) for process in self.processes)
