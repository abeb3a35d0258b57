"""Slow and piled-up clients against a real `labfleet serve` (security issue item 7).

Attacking sockets connect from 127.0.0.2 and up (all of 127.0.0.0/8 is this machine's
loopback), so the per-address cap does not hit the /health probe on 127.0.0.1.
"""

from __future__ import annotations

import selectors
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from backend.api.throttle import Offenders
from labfleet_cli.stack import Stack
from tests.integration.probes import HealthProbe

pytestmark = pytest.mark.alone  # see Makefile: run with nothing beside it

HEADER_TIMEOUT_S = 2.0
BODY_TIMEOUT_S = 2.0
PER_ADDRESS = 64
PARTIAL_HEAD = b"GET /api/v1/health HTTP/1.1\r\nHost: rrc\r\nX-Slow: "


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(Path(tmp_path_factory.mktemp("slow")) / "run") as stack:
        stack.env.update(
            {
                "LABFLEET_LIVE_VIEW_ENABLED": "false",
                "LABFLEET_HEADER_TIMEOUT_S": str(HEADER_TIMEOUT_S),
                "LABFLEET_BODY_TIMEOUT_S": str(BODY_TIMEOUT_S),
                "LABFLEET_MAX_CONNECTIONS_PER_ADDRESS": str(PER_ADDRESS),
            }
        )
        stack.start_server()
        yield stack


def connect(stack: Stack, source: str) -> socket.socket:
    address = ("127.0.0.1", stack.port)
    return socket.create_connection(address, timeout=5, source_address=(source, 0))


def read_response(sock: socket.socket) -> bytes:
    """One whole HTTP response (head and Content-Length body), however it is split."""
    data = b""
    while b"\r\n\r\n" not in data:
        data += sock.recv(4096)
    head, _, body = data.partition(b"\r\n\r\n")
    length = next(
        int(line.split(b":", 1)[1])
        for line in head.split(b"\r\n")
        if line.lower().startswith(b"content-length:")
    )
    while len(body) < length:
        body += sock.recv(4096)
    return data


def wait_closed(sockets: list[socket.socket], timeout: float) -> tuple[float, list[bytes]]:
    """Read every socket until the server closes it; seconds taken and what each got."""
    received = {s.fileno(): b"" for s in sockets}
    selector = selectors.DefaultSelector()
    for s in sockets:
        s.setblocking(False)
        selector.register(s, selectors.EVENT_READ)
    start = time.monotonic()
    open_count = len(sockets)
    while open_count and time.monotonic() - start < timeout:
        for key, _ in selector.select(timeout=0.5):
            sock: socket.socket = key.fileobj  # type: ignore[assignment]
            try:
                chunk = sock.recv(4096)
            except ConnectionResetError:
                chunk = b""
            if chunk:
                received[sock.fileno()] += chunk
            else:
                selector.unregister(sock)
                open_count -= 1
    selector.close()
    assert open_count == 0, f"{open_count} of {len(sockets)} connections still open"
    return time.monotonic() - start, list(received.values())


def test_a_thousand_half_open_connections_are_closed_after_the_head_timeout(
    server: Stack,
) -> None:
    sockets = []
    with HealthProbe(server.base_url) as probe:
        for k in range(1000):
            sock = connect(server, f"127.0.0.{2 + k // 50}")  # 50 per address, 20 addresses
            if k % 2:
                sock.sendall(PARTIAL_HEAD)  # half a head; the rest never comes
            sockets.append(sock)
        # from the last connect until the server has closed every one
        seconds, answers = wait_closed(sockets, timeout=HEADER_TIMEOUT_S + 20)
    for s in sockets:
        s.close()
    assert seconds < HEADER_TIMEOUT_S + 10
    with_head = answers[1::2]
    assert all(a.startswith(b"HTTP/1.1 408 ") for a in with_head), with_head[:3]
    assert all(a == b"" for a in answers[::2])  # nothing sent, nothing answered: just closed
    assert probe.failures == 0
    assert probe.p99() < 1.0, sorted(probe.latencies)[-5:]


def test_a_head_trickled_byte_by_byte_is_cut_at_the_deadline(server: Stack) -> None:
    sock = connect(server, "127.0.0.30")
    sock.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: rrc\r\n\r\n")  # one good request
    assert read_response(sock).startswith(b"HTTP/1.1 200 ")
    start = time.monotonic()
    sock.settimeout(0.3)
    answer = b""
    try:
        for byte in PARTIAL_HEAD * 10:
            sock.sendall(bytes([byte]))
            try:
                answer += sock.recv(4096)
                if answer:
                    break
            except TimeoutError:
                continue
    except (BrokenPipeError, ConnectionResetError):
        pass
    sock.close()
    assert answer.startswith(b"HTTP/1.1 408 ")
    assert time.monotonic() - start < HEADER_TIMEOUT_S + 2


def test_connections_over_the_per_address_cap_get_503_and_others_still_connect(
    server: Stack,
) -> None:
    held = [connect(server, "127.0.0.40") for _ in range(PER_ADDRESS)]
    time.sleep(0.2)
    extra = connect(server, "127.0.0.40")
    _, (answer,) = wait_closed([extra], timeout=5)
    assert answer.startswith(b"HTTP/1.1 503 ")
    assert f"more than {PER_ADDRESS} connections from your address".encode() in answer
    assert server.api("GET", "/health", auth=False)["status"] == "ok"  # from 127.0.0.1
    wait_closed(held, timeout=HEADER_TIMEOUT_S + 10)  # idle ones time out, freeing the slots
    for s in held:
        s.close()
    again = connect(server, "127.0.0.40")
    again.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: rrc\r\nConnection: close\r\n\r\n")
    _, (answer,) = wait_closed([again], timeout=5)
    assert answer.startswith(b"HTTP/1.1 200 ")


def test_a_body_that_does_not_arrive_in_time_is_408(server: Stack) -> None:
    sock = connect(server, "127.0.0.50")
    start = time.monotonic()
    sock.sendall(
        b"POST /api/v1/auth/token HTTP/1.1\r\nHost: rrc\r\nContent-Type: application/json\r\n"
        b'Content-Length: 100\r\n\r\n{"username": '
    )
    _, (answer,) = wait_closed([sock], timeout=BODY_TIMEOUT_S + 10)
    assert answer.startswith(b"HTTP/1.1 408 ")
    assert b"did not arrive within 2 s" in answer
    assert BODY_TIMEOUT_S - 0.5 < time.monotonic() - start < BODY_TIMEOUT_S + 5


def test_a_declared_body_over_the_cap_is_413_before_it_is_sent(server: Stack) -> None:
    sock = connect(server, "127.0.0.51")
    sock.sendall(
        b"PUT /api/v1/map HTTP/1.1\r\nHost: rrc\r\nContent-Type: application/json\r\n"
        b"Content-Length: 999999999\r\n\r\n"
    )
    _, (answer,) = wait_closed([sock], timeout=5)
    assert answer.startswith(b"HTTP/1.1 413 ")


def test_an_address_guessing_credentials_is_refused_at_the_door(server: Stack) -> None:
    guess = b"GET /api/v1/robots HTTP/1.1\r\nHost: rrc\r\nAuthorization: Bearer guess\r\n\r\n"
    sock = connect(server, "127.0.0.60")
    for _ in range(Offenders().limit):  # one keep-alive connection, guess after guess
        sock.sendall(guess)
        assert read_response(sock).startswith(b"HTTP/1.1 401 ")
    sock.close()
    refused = connect(server, "127.0.0.60")
    refused.sendall(guess)
    _, (answer,) = wait_closed([refused], timeout=5)
    assert answer.startswith(b"HTTP/1.1 429 ")
    assert b"too many failed credentials from your address" in answer
    other = connect(server, "127.0.0.61")  # only that address
    other.sendall(guess)
    assert read_response(other).startswith(b"HTTP/1.1 401 ")
    other.close()
    assert server.api("GET", "/health", auth=False)["status"] == "ok"
