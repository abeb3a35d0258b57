"""A gateway process: serves the robot websockets the server hands over (`backend.gateway`).

`python -m backend.gateway.process DATA_FD HANDOVER_FD CONFIG_JSON`, started by
`backend.gateway.link`. It exits when the server's end of the data socket closes.

Each connection arrives with its request head already read. The gateway answers the
websocket handshake (websockets' sans-I/O protocol on the raw socket), asks the server who
the token belongs to (`AUTH`; the tokens stay in the hub), waits for the hello and checks
it as the in-process route does, then reads messages: a bad one gets an `error` reply here
and the server never sees it; a state report replaces the robot's previous one until the
next tick, when the newest of every robot goes to the server in one `STATES` frame; every
other message (rate-limited as in the route) is forwarded at once, after the robot's
pending state, so the server sees each robot's messages in the order it sent them.
"""

from __future__ import annotations

import asyncio
import json
import logging
import signal
import socket
import sys
from dataclasses import dataclass, field
from urllib.parse import urlsplit

from websockets.http11 import Request
from websockets.protocol import State as WsState
from websockets.server import ServerProtocol

from backend import heap
from backend.gateway import frames, rules, wire
from robot_agent import protocol as p

log = logging.getLogger("backend.gateway")

CLOSE_WAIT_S = 5.0  # a robot that does not answer our close frame is cut off after this
MAX_WRITE_BUFFER = 4 * 1024 * 1024  # unread bytes to one robot before it is cut off
EXIT_FLUSH_S = 0.3  # for the last frames to the robots when the server goes
DATA_SEND_BUFFER = 64 * 1024  # kernel buffer of the data socket towards the server


@dataclass(frozen=True)
class GatewayConfig:
    """What a gateway process needs of the server's settings (passed as JSON)."""

    tick_s: float = 0.02
    allowed_origins: list[str] = field(default_factory=list)
    trusted_proxies: list[str] = field(default_factory=list)
    hello_timeout_s: float = rules.HELLO_TIMEOUT_S
    messages_per_s: float = rules.MESSAGES_PER_S
    max_frame_bytes: int = rules.MAX_FRAME_BYTES

    def to_json(self) -> str:
        return json.dumps(self.__dict__)

    @classmethod
    def from_json(cls, text: str) -> GatewayConfig:
        return cls(**json.loads(text))


class RobotSocket(asyncio.Protocol):
    """One robot's websocket in the gateway: handshake, hello, then its messages.

    The handshake is websockets' sans-I/O protocol; the frames after it are read by
    `frames.FrameReader` (a fraction of the cost per frame)."""

    def __init__(self, gateway: Gateway, conn_id: int, peer: str, head: bytes) -> None:
        self.gateway = gateway
        self.conn_id = conn_id
        self.peer = peer
        self.handshake = ServerProtocol(max_size=gateway.config.max_frame_bytes)
        self.frames: frames.FrameReader | None = None  # once the handshake is answered
        self.transport: asyncio.Transport | None = None
        self.phase = "handshake"  # -> auth -> hello -> open -> closing -> closed
        self.robot_id: str | None = None
        self._head = head
        self._request: Request | None = None
        self._parts: list[bytes] = []  # fragments of the message being received
        self._size = 0
        self._timer: asyncio.TimerHandle | None = None
        self._budget = rules.MessageBudget(gateway.loop.time(), gateway.config.messages_per_s)

    # ------------------------------------------------------------ transport events

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]  # uvloop's is no subclass
        head, self._head = self._head, b""
        self.data_received(head)

    def data_received(self, data: bytes) -> None:
        if self.frames is None:
            self._handshake_data(data)
            return
        try:
            received = self.frames.feed(data)
        except frames.FrameError as exc:
            self.close(exc.code, exc.reason)
            return
        for opcode, fin, payload in received:
            if self.phase not in ("hello", "open"):
                if opcode == frames.CLOSE and self.transport is not None:
                    self.transport.close()  # the answer to our close frame
                return
            if opcode in (frames.TEXT, frames.BINARY, frames.CONT):
                self._on_fragment(opcode, payload, fin)
            elif opcode == frames.PING:
                self._write(frames.encode(frames.PONG, payload))
            elif opcode == frames.CLOSE:
                code = int.from_bytes(payload[:2], "big") if len(payload) >= 2 else 1000
                self._write(frames.encode(frames.CLOSE, frames.close_payload(code, "")))
                self.phase = "closing"
                if self.transport is not None:
                    self.transport.close()
                return

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_timer()
        self.phase = "closed"
        self.gateway.forget(self, announce=self.robot_id is not None)  # it passed AUTH

    def _write(self, data: bytes) -> None:
        transport = self.transport
        if transport is None or transport.is_closing():
            return
        transport.write(data)
        if transport.get_write_buffer_size() > MAX_WRITE_BUFFER:
            log.warning("robot %s reads nothing; cutting it off", self.robot_id)
            self.abort()

    def abort(self) -> None:
        if self.transport is not None:
            self.transport.abort()

    def _cancel_timer(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    # ------------------------------------------------------------ handshake and hello

    def _handshake_data(self, data: bytes) -> None:
        self.handshake.receive_data(data)
        for event in self.handshake.events_received():
            if isinstance(event, Request) and self.phase == "handshake":
                self._on_request(event)
        self._send_handshake()

    def _send_handshake(self) -> None:
        for data in self.handshake.data_to_send():
            if data:
                self._write(data)
            elif self.transport is not None:  # refused: the server closes the connection
                self.transport.close()

    def _on_request(self, request: Request) -> None:
        if urlsplit(request.path).path != rules.ROBOT_SOCKET_PATH:
            self._reject(404, "not the robot socket")
            return
        host = request.headers.get("Host", "")
        origin = request.headers.get("Origin")
        if rules.is_foreign_origin(origin, host, self.gateway.config.allowed_origins):
            self._reject(403, "foreign origin")
            return
        self._request = request
        self.phase = "auth"
        token = rules.bearer_token(request.headers.get("Authorization")) or ""
        self.peer = rules.forwarded_client(
            self.peer, request.headers.get("X-Forwarded-For"), self.gateway.config.trusted_proxies
        )
        self.gateway.send(
            wire.frame(wire.AUTH, self.conn_id, token.encode() + b"\0" + self.peer.encode())
        )

    def _reject(self, status: int, text: str) -> None:
        self.phase = "closing"
        self.handshake.send_response(self.handshake.reject(status, text))
        self._send_handshake()

    def authenticated(self, robot_id: str | None) -> None:
        """The server's answer to `AUTH`: accept the handshake, then close 4401 if refused."""
        if self.phase != "auth" or self._request is None:
            return
        request, self._request = self._request, None
        self.handshake.send_response(self.handshake.accept(request))
        if self.handshake.state is not WsState.OPEN:  # not a valid websocket handshake (400)
            self.phase = "closing"
            self._send_handshake()
            return
        for data in self.handshake.data_to_send():  # the 101 response
            self._write(data)
        self.frames = frames.FrameReader(self.gateway.config.max_frame_bytes)
        self.phase = "hello"
        if robot_id is None:
            self.close(rules.CLOSE_UNAUTHORIZED, "missing or invalid robot token")
            return
        self.robot_id = robot_id
        self._timer = self.gateway.loop.call_later(
            self.gateway.config.hello_timeout_s, self.close, rules.CLOSE_FORBIDDEN, "no hello"
        )

    def _on_fragment(self, opcode: int, data: bytes, fin: bool) -> None:
        if (opcode == frames.CONT) != bool(self._parts):
            self.close(frames.CLOSE_PROTOCOL_ERROR, "unexpected continuation frame")
            return
        self._parts.append(data)
        self._size += len(data)
        if self._size > self.gateway.config.max_frame_bytes:
            self.close(frames.CLOSE_TOO_BIG, "message too big")
            return
        if not fin:
            return
        raw = self._parts[0] if len(self._parts) == 1 else b"".join(self._parts)
        self._parts, self._size = [], 0
        if self.phase == "hello":
            self._on_hello(raw)
        else:
            self._on_message(raw)

    def _on_hello(self, raw: bytes) -> None:
        assert self.robot_id is not None
        self._cancel_timer()
        try:
            message = p.parse_to_server(raw)
        except p.ProtocolError as exc:
            self.send_text(rules.error_text(exc.code, exc.message, exc.ref_seq))
            self.close(rules.CLOSE_FORBIDDEN, "first message must be hello")
            return
        problem = rules.hello_problem(message, self.robot_id)
        if problem is not None:
            code, text, reason = problem
            self.send_text(rules.error_text(code, text, message.seq))
            self.close(rules.CLOSE_FORBIDDEN, reason)
            return
        self.phase = "open"
        self.gateway.send(wire.frame(wire.HELLO, self.conn_id, raw))

    # ------------------------------------------------------------ messages

    def _on_message(self, raw: bytes) -> None:
        gateway = self.gateway
        gateway.heard(self.conn_id)
        try:
            message = p.parse_to_server(raw)
        except p.ProtocolError as exc:
            log.info("robot %s sent a bad message: %s", self.robot_id, exc.message)
            self.send_text(rules.error_text(exc.code, exc.message, exc.ref_seq))
            return
        if isinstance(message, p.State):
            gateway.states[self.conn_id] = raw
            return
        if not self._budget.take(gateway.loop.time()):
            limit = f"more than {self._budget.per_s:g} messages/s"
            self.send_text(rules.error_text("rate_limited", limit, message.seq))
            return
        pending = gateway.states.pop(self.conn_id, None)
        if pending is not None:  # the state it sent before this message comes first
            gateway.send(wire.states_frame([(self.conn_id, pending)]))
        gateway.send(wire.frame(wire.MESSAGE, self.conn_id, raw))

    def send_text(self, text: str) -> None:
        if self.phase in ("hello", "open"):
            self._write(frames.encode(frames.TEXT, text.encode()))

    def close(self, code: int, reason: str) -> None:
        """Send a close frame (the robot answers it, then we close), or end the TCP
        connection before the handshake is done."""
        self._cancel_timer()
        if self.frames is not None and self.phase in ("hello", "open"):
            self._write(frames.encode(frames.CLOSE, frames.close_payload(code, reason)))
            self.phase = "closing"
            self._timer = self.gateway.loop.call_later(CLOSE_WAIT_S, self.abort)
        elif self.phase != "closing" and self.transport is not None:
            self.transport.close()


class Gateway:
    """The robot connections of this process and its link to the server."""

    def __init__(self, config: GatewayConfig, loop: asyncio.AbstractEventLoop) -> None:
        self.config = config
        self.loop = loop
        self.sockets: dict[int, RobotSocket] = {}
        self.states: dict[int, bytes] = {}  # newest state per connection since the tick
        self._heard: set[int] = set()  # connections that sent anything since the tick
        self._next_id = 1
        self._writer: asyncio.StreamWriter | None = None

    def send(self, data: bytes) -> None:
        if self._writer is not None and not self._writer.is_closing():
            self._writer.write(data)

    def heard(self, conn_id: int) -> None:
        self._heard.add(conn_id)

    def forget(self, robot_socket: RobotSocket, announce: bool) -> None:
        self.sockets.pop(robot_socket.conn_id, None)
        self.states.pop(robot_socket.conn_id, None)
        self._heard.discard(robot_socket.conn_id)
        if announce:
            self.send(wire.frame(wire.GONE, robot_socket.conn_id))

    async def run(self, data: socket.socket, handover: socket.socket) -> None:
        # A small kernel buffer towards the server: what it has not read yet waits here,
        # where the next tick can still replace it (`_tick`).
        data.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, DATA_SEND_BUFFER)
        reader, self._writer = await asyncio.open_unix_connection(sock=data)
        handover.setblocking(False)
        self.loop.add_reader(handover.fileno(), self._take_over, handover)
        ticker = asyncio.create_task(self._tick())
        try:
            await self._read(reader)
        finally:
            ticker.cancel()
            self.loop.remove_reader(handover.fileno())
            # What the server sent last (its close frames) still goes out.
            for robot_socket in list(self.sockets.values()):
                if robot_socket.transport is not None:
                    robot_socket.transport.close()
            await asyncio.sleep(EXIT_FLUSH_S)

    def _take_over(self, handover: socket.socket) -> None:
        while True:
            try:
                taken = wire.take_over(handover)
            except BlockingIOError:
                return
            except (OSError, ValueError) as exc:
                log.warning("bad hand-over: %s", exc)
                return
            if taken is None:
                return
            sock, peer, head = taken
            sock.setblocking(False)
            conn_id, self._next_id = self._next_id, self._next_id + 1
            robot_socket = RobotSocket(self, conn_id, peer, head)
            self.sockets[conn_id] = robot_socket
            self.loop.create_task(self._connect(sock, robot_socket))

    async def _connect(self, sock: socket.socket, robot_socket: RobotSocket) -> None:
        try:
            await self.loop.connect_accepted_socket(lambda: robot_socket, sock)
        except OSError:
            self.sockets.pop(robot_socket.conn_id, None)
            sock.close()

    async def _tick(self) -> None:
        """Every `tick_s`: the newest state of each robot heard, in one frame.

        While the server has not read the previous frame, states are kept (newest wins)
        instead of queued: a server that falls behind gets fewer, fresher states, never a
        backlog of stale ones."""
        assert self._writer is not None
        transport = self._writer.transport
        while True:
            await asyncio.sleep(self.config.tick_s)
            if not self._heard or transport.get_write_buffer_size() > 0:
                continue
            heard, self._heard = self._heard, set()
            states, self.states = self.states, {}
            self.send(wire.states_frame((c, states.get(c, b"")) for c in heard))

    async def _read(self, reader: asyncio.StreamReader) -> None:
        while True:
            try:
                kind, conn_id, body = await wire.read_frame(reader)
            except asyncio.IncompleteReadError:
                return  # the server is gone: so are we
            robot_socket = self.sockets.get(conn_id)
            if robot_socket is None:
                continue  # closed meanwhile
            if kind == wire.SEND:
                robot_socket.send_text(body.decode())
            elif kind == wire.CLOSE:
                robot_socket.close(*wire.close_body(body))
            elif kind == wire.AUTHED:
                robot_socket.authenticated(body.decode() or None)


def main(argv: list[str]) -> int:
    data_fd, handover_fd, config_json = int(argv[0]), int(argv[1]), argv[2]
    # The server ends us by closing the data socket (also when it is killed): a signal to
    # its process group must not drop the robots before the server has said goodbye.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s gateway: %(message)s")
    logging.getLogger("websockets").setLevel(logging.WARNING)  # a line per connection
    config = GatewayConfig.from_json(config_json)
    heap.settle()
    data = socket.socket(fileno=data_fd)
    handover = socket.socket(fileno=handover_fd)
    try:
        import uvloop

        runner = asyncio.Runner(loop_factory=uvloop.new_event_loop)
    except ImportError:  # pragma: no cover - uvicorn[standard] brings it
        runner = asyncio.Runner()
    with runner:
        runner.run(Gateway(config, runner.get_loop()).run(data, handover))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
