"""Slow and piled-up clients: a request-head deadline and connection caps for uvicorn.

Uvicorn (0.30 to at least 0.58) has no timeout for reading a request head: its keep-alive
timer is only armed after a response, and every byte received cancels it. A connection
that sends nothing, or half a head one byte at a time, is kept open for ever; 1,000 such
connections stayed open for over 60 s and 20,000 used up the server's file descriptors.

`guarded_protocol` subclasses uvicorn's HTTP protocol (httptools or h11, whichever
uvicorn would pick) so that each connection
- must complete each request head within `header_timeout_s` of connecting, or of the
  previous response: otherwise it is closed (with a 408 if part of a head came);
- counts against `max_per_address` open connections from its IP address and
  `max_connections` in all; one over either is answered 503 and closed at once;
- is refused with 429 at once while its address is blocked for failing to authenticate
  again and again (`backend.api.throttle.Offenders`).
A connection upgraded to a websocket leaves both counts (robots and browsers hold one each
for hours; their handshake and messages are the websocket routes' business). The request
*body* has its own deadline in `backend.middleware.RequestGuard`.

With robot gateways running (`backend.gateway`), a connection whose first request head is
`GET /api/v1/robots/ws` is handed over to one, socket and head, before HTTP sees the head.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
from collections import Counter
from collections.abc import Callable
from typing import Any, Protocol

from backend.gateway.rules import ROBOT_SOCKET_PATH

WEBSOCKET_SEND_BUFFER = 128 * 1024  # bytes of kernel send buffer per websocket
BLOCKED_DELAY_S = 1.0  # a blocked address waits this long for its refusal

_REFUSED = (
    b"HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\n"
    b"connection: close\r\ncontent-length: %d\r\n\r\n%s"
)
_BLOCKED = (
    b"HTTP/1.1 429 Too Many Requests\r\ncontent-type: application/json\r\n"
    b"retry-after: 30\r\nconnection: close\r\ncontent-length: %d\r\n\r\n%s"
)
_TIMED_OUT = (
    b"HTTP/1.1 408 Request Timeout\r\ncontent-type: application/json\r\n"
    b"connection: close\r\ncontent-length: %d\r\n\r\n%s"
)


_ROBOT_HEADS = (
    b"GET " + ROBOT_SOCKET_PATH.encode() + b" ",
    b"GET " + ROBOT_SOCKET_PATH.encode() + b"?",
)
MAX_ROBOT_HEAD = 16 * 1024  # a longer head is left to HTTP (which refuses it)


class RobotHandOver(Protocol):
    def hand_over(self, fd: int, peer: str, head: bytes) -> bool: ...


def robot_head(data: bytes) -> bool | None:
    """Whether `data`, the start of a connection, is a robot socket's request head: True
    once the whole head is there, False as soon as it cannot be one, None while unsure."""
    start = data[: len(_ROBOT_HEADS[0])]
    if not any(head.startswith(start) for head in _ROBOT_HEADS):
        return False
    if len(data) < len(_ROBOT_HEADS[0]):
        return None
    if b"\r\n\r\n" in data:
        return True
    return None if len(data) <= MAX_ROBOT_HEAD else False


def _response(template: bytes, detail: str) -> bytes:
    body = b'{"detail": "%s"}' % detail.encode()
    return template % (len(body), body)


def base_protocol(http: str = "auto") -> type[asyncio.Protocol]:
    """The HTTP protocol class uvicorn would use for `http` ("auto", "httptools", "h11")."""
    if http in ("auto", "httptools"):
        try:
            from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol
        except ImportError:
            if http == "httptools":
                raise
        else:
            return HttpToolsProtocol
    from uvicorn.protocols.http.h11_impl import H11Protocol

    return H11Protocol


def guarded_protocol(
    *,
    header_timeout_s: float,
    max_per_address: int,
    max_connections: int,
    blocked: Callable[[str], bool] = lambda address: False,
    trusted: frozenset[str] = frozenset(),
    base: type[asyncio.Protocol] | None = None,
    robot_gateways: Callable[[], RobotHandOver | None] = lambda: None,
) -> type[asyncio.Protocol]:
    """A uvicorn HTTP protocol class with the head deadline and caps (0 = no cap).

    A connection from an address `blocked` says is refused (429) as soon as it is made.
    `trusted` proxies (which speak for many clients) have no per-address cap. While
    `robot_gateways()` gives gateways, robot sockets go to them.
    """
    parent: Any = base or base_protocol()
    open_per_address: Counter[str] = Counter()

    class GuardedProtocol(parent):  # type: ignore[misc, valid-type]
        _address: str | None = None
        _head_timer: asyncio.TimerHandle | None = None
        _head_bytes = 0
        _held = False  # a blocked address's connection, waiting for its refusal
        _sniffed: bytes | None = None  # the first bytes, while they may be a robot's head

        def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
            peer = transport.get_extra_info("peername")  # asyncio's copy: no system call
            if peer and blocked(peer[0]):
                # Answered only after a pause (what it sends meanwhile is dropped), and
                # without setting up HTTP: a client retrying at once in a loop then costs
                # one connection a second, not thousands.
                self.transport = transport
                self._held = True
                self.loop.call_later(
                    BLOCKED_DELAY_S,
                    self._refuse,
                    "too many failed credentials from your address",
                    _BLOCKED,
                )
                return
            super().connection_made(transport)
            self._address = self.client[0] if self.client else "?"
            open_per_address[self._address] += 1
            if (
                max_per_address
                and open_per_address[self._address] > max_per_address
                and self._address not in trusted
            ):
                detail = f"more than {max_per_address} connections from your address"
                self._refuse(detail)
            elif max_connections and len(self.connections) > max_connections:
                self._refuse(f"the server has more than {max_connections} connections")
            else:
                self._arm_head_timer()
                if robot_gateways() is not None:
                    self._sniffed = b""

        def connection_lost(self, exc: Exception | None) -> None:
            if self._held:
                return  # HTTP was never set up
            self._release()
            super().connection_lost(exc)

        def data_received(self, data: bytes) -> None:
            if self._held:
                return
            if self._sniffed is not None:
                data = self._sniff(data)
                if not data:
                    return
            self._head_bytes += len(data)
            cycle = self.cycle
            super().data_received(data)
            if self.cycle is not cycle:  # a request head was parsed: its ASGI cycle began
                self._disarm_head_timer()

        def _sniff(self, data: bytes) -> bytes:
            """Hand a robot's connection over (nothing left for HTTP), or give back the
            bytes HTTP is to parse."""
            assert self._sniffed is not None
            data = self._sniffed + data
            verdict = robot_head(data)
            if verdict is None:
                self._sniffed = data
                return b""
            self._sniffed = None
            if verdict and self._hand_over(data):
                return b""
            return data

        def _hand_over(self, head: bytes) -> bool:
            gateways = robot_gateways()
            sock = self.transport.get_extra_info("socket")
            if gateways is None or sock is None:
                return False
            self._small_send_buffer()
            if not gateways.hand_over(sock.fileno(), self.client[0] if self.client else "", head):
                return False
            # The gateway has its own descriptor of the connection: closing ours ends
            # nothing for the robot.
            self.transport.abort()
            return True

        def on_response_complete(self) -> None:
            super().on_response_complete()
            if self.transport.is_closing():
                return
            if self.cycle is None or self.cycle.response_complete:
                self._head_bytes = 0
                self._arm_head_timer()  # now waiting for the next request's head

        def handle_websocket_upgrade(self, *args: Any) -> None:
            self._release()
            self._small_send_buffer()
            super().handle_websocket_upgrade(*args)

        def _small_send_buffer(self) -> None:
            """A websocket peer that stops reading should block the server's writes soon:
            with the kernel's default (megabytes on loopback), hundreds of idle events
            subscribers would each take megabytes of frames first, all copied for
            nothing. `WEBSOCKET_SEND_BUFFER` still carries frames at LAN speed."""
            sock = self.transport.get_extra_info("socket")
            if sock is not None:
                with contextlib.suppress(OSError):
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, WEBSOCKET_SEND_BUFFER)

        def _arm_head_timer(self) -> None:
            self._disarm_head_timer()
            self._head_timer = self.loop.call_later(header_timeout_s, self._head_timed_out)

        def _disarm_head_timer(self) -> None:
            if self._head_timer is not None:
                self._head_timer.cancel()
                self._head_timer = None

        def _head_timed_out(self) -> None:
            self._head_timer = None
            if self.transport.is_closing():
                return
            if self._head_bytes:
                detail = f"the request head did not arrive within {header_timeout_s:g} s"
                self.transport.write(_response(_TIMED_OUT, detail))
            self.transport.close()

        def _refuse(self, detail: str, template: bytes = _REFUSED) -> None:
            if self.transport.is_closing():
                return
            self.transport.write(_response(template, detail))
            self.transport.close()

        def _release(self) -> None:
            self._disarm_head_timer()
            if self._address is not None:
                open_per_address[self._address] -= 1
                if open_per_address[self._address] <= 0:
                    del open_per_address[self._address]
                self._address = None

    GuardedProtocol.__name__ = GuardedProtocol.__qualname__ = f"Guarded{parent.__name__}"
    return GuardedProtocol
