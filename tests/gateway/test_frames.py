"""The gateway's frame reader, the server<->gateway frames, the hand-over of a socket, and the
client address behind proxies."""

from __future__ import annotations

import os
import socket

import pytest
from websockets.client import ClientProtocol
from websockets.frames import Frame, Opcode
from websockets.server import ServerProtocol
from websockets.uri import parse_uri

from backend.connections import robot_head
from backend.gateway import frames, rules, wire

MAX = 4096


def open_client() -> ClientProtocol:
    """websockets' own client protocol, past its handshake with websockets' server."""
    client = ClientProtocol(parse_uri("ws://x/api/v1/robots/ws"))
    server = ServerProtocol()
    client.send_request(client.connect())
    server.receive_data(b"".join(client.data_to_send()))
    [request] = server.events_received()
    server.send_response(server.accept(request))
    client.receive_data(b"".join(server.data_to_send()))
    client.events_received()
    return client


def client_frames(*items: Frame) -> bytes:
    """What a real websocket client (masking its frames) sends for `items`."""
    client = open_client()
    for item in items:
        client.send_frame(item)
    return b"".join(client.data_to_send())


def test_reads_masked_frames_of_every_length_split_anywhere() -> None:
    texts = [b"", b"a" * 125, b"b" * 126, b"c" * 3000]
    data = client_frames(*(Frame(Opcode.TEXT, t) for t in texts), Frame(Opcode.PING, b"hi"))
    reader = frames.FrameReader(MAX)
    got = []
    for at in range(0, len(data), 7):  # seven bytes at a time: heads split too
        got += reader.feed(data[at : at + 7])
    assert got == [(frames.TEXT, True, t) for t in texts] + [(frames.PING, True, b"hi")]


def test_fragments_keep_their_fin_bits() -> None:
    data = client_frames(Frame(Opcode.TEXT, b"ab", fin=False), Frame(Opcode.CONT, b"cd", fin=True))
    assert frames.FrameReader(MAX).feed(data) == [
        (frames.TEXT, False, b"ab"),
        (frames.CONT, True, b"cd"),
    ]


@pytest.mark.parametrize(
    ("data", "code", "says"),
    [
        (bytes((0x81, 0x02)) + b"hi", 1002, "masked"),  # a client's frame must be masked
        (bytes((0xC1, 0x80)) + os.urandom(4), 1002, "reserved"),  # RSV1 without extensions
        (bytes((0x89, 0xFE)) + (200).to_bytes(2, "big") + os.urandom(4), 1002, "control"),
        (bytes((0x83, 0x80)) + os.urandom(4), 1002, "opcode"),
        (bytes((0x81, 0xFF)) + (MAX + 1).to_bytes(8, "big"), 1009, "bytes"),
    ],
    # Named, not by their bytes: the random masks would give each xdist worker other ids.
    ids=["unmasked", "reserved-bit", "long-control", "unknown-opcode", "too-long"],
)
def test_refuses_what_a_server_must_refuse(data: bytes, code: int, says: str) -> None:
    with pytest.raises(frames.FrameError) as refused:
        frames.FrameReader(MAX).feed(data)
    assert refused.value.code == code and says in refused.value.reason


@pytest.mark.parametrize("size", [0, 125, 126, 65535, 65536])
def test_server_frames_read_back_by_a_real_client(size: int) -> None:
    client = open_client()
    payload = b"x" * size
    client.receive_data(frames.encode(frames.TEXT, payload))
    [frame] = client.events_received()
    assert (frame.opcode, frame.data, frame.fin) == (Opcode.TEXT, payload, True)


def test_state_batches_round_trip_with_heard_only_entries() -> None:
    items = [(1, b'{"a":1}'), (7, b""), (2**32 - 1, b"x" * 70_000)]
    data = wire.states_frame(items)
    assert data[4:5] == wire.STATES and int.from_bytes(data[:4], "big") == len(data) - 4
    assert list(wire.states_items(data[5:])) == items


def test_a_handed_over_socket_is_the_same_connection() -> None:
    server_side, client_side = socket.socketpair()
    channel, gateway_end = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    with server_side, client_side, channel, gateway_end:
        wire.hand_over(channel, server_side.fileno(), "10.0.0.7", b"GET / HTTP/1.1\r\n\r\n")
        server_side.close()  # the server's copy closes: the connection lives on
        taken = wire.take_over(gateway_end)
        assert taken is not None
        sock, peer, head = taken
        with sock:
            assert (peer, head) == ("10.0.0.7", b"GET / HTTP/1.1\r\n\r\n")
            client_side.sendall(b"ping")
            assert sock.recv(4) == b"ping"
            sock.sendall(b"pong")
            assert client_side.recv(4) == b"pong"


@pytest.mark.parametrize(
    ("data", "verdict"),
    [
        (b"GET /api/v1/robots/ws HTTP/1.1\r\nHost: x\r\n\r\n", True),
        (b"GET /api/v1/robots/ws?x=1 HTTP/1.1\r\nHost: x\r\n\r\n", True),
        (b"GET /api/v1/robots/ws HTTP/1.1\r\nHost: x\r\n", None),  # more to come
        (b"GET /api/v1/rob", None),
        (b"GET /api/v1/robots/wss HTTP/1.1\r\n\r\n", False),
        (b"GET /api/v1/robots HTTP/1.1\r\n\r\n", False),
        (b"POST /api/v1/robots/ws HTTP/1.1\r\n\r\n", False),
        (b"GET /api/v1/events HTTP/1.1\r\n\r\n", False),
        (b"GET /api/v1/robots/ws HTTP/1.1\r\n" + b"X: y\r\n" * 5000, False),  # too long
    ],
)
def test_which_request_heads_go_to_a_gateway(data: bytes, verdict: bool | None) -> None:
    assert robot_head(data) is verdict


@pytest.mark.parametrize(
    ("peer", "forwarded", "client"),
    [
        ("203.0.113.7", "192.0.2.9", "203.0.113.7"),  # not a proxy: its header is not believed
        ("127.0.0.1", None, "127.0.0.1"),
        ("127.0.0.1", "192.0.2.9", "192.0.2.9"),
        ("127.0.0.1", "198.51.100.1, 192.0.2.9, 10.0.0.5", "192.0.2.9"),  # via a second proxy
        ("10.0.0.5", "192.0.2.9", "192.0.2.9"),  # a proxy in a trusted network
        ("127.0.0.1", "10.0.0.6, 10.0.0.5", "10.0.0.6"),  # all proxies: the first
    ],
)
def test_the_client_address_is_uvicorns(peer: str, forwarded: str | None, client: str) -> None:
    trusted = ["127.0.0.1", "::1", "10.0.0.0/8"]
    assert rules.forwarded_client(peer, forwarded, trusted) == client
