"""Frames between the server and a gateway process, over a Unix stream socket.

Each frame is a 4-byte big-endian length (of what follows it), one byte of kind, and, for
all kinds but `STATES`, the 4-byte id of the robot connection the frame is about (the
gateway numbers its connections) followed by the body. Binary, not JSON: the state batch
carries every robot's newest report ten times a second, and its framing must cost the
server next to nothing beyond the reports themselves.

The hand-over of a socket goes over a second, datagram socket (`hand_over`): the
connection's file descriptor with the peer's address and the request head already read.
"""

from __future__ import annotations

import asyncio
import socket
import struct
from collections.abc import Iterable, Iterator

# gateway -> server
AUTH = b"A"  # token (UTF-8, may be empty) NUL peer address: who is this?
HELLO = b"H"  # the robot's hello, raw, checked against the robot the token belongs to
MESSAGE = b"M"  # a hard message (job event, lease, ack, ...), raw and valid, in order
STATES = b"S"  # a batch: per robot connection heard this tick, its id and newest state
GONE = b"D"  # the connection closed (once AUTH named its robot)
# server -> gateway
AUTHED = b"a"  # the robot id of the token (empty: refused)
SEND = b"o"  # text to send to the robot
CLOSE = b"c"  # 2-byte close code, then the reason (UTF-8)

_HEAD = struct.Struct("!IcI")  # length, kind, connection id
_LENGTH = struct.Struct("!I")
_ITEM = struct.Struct("!II")  # connection id, state length (0: heard, no state)
_CODE = struct.Struct("!H")
MAX_FRAME = 16 * 1024 * 1024  # a frame longer than this means the peer is broken
MAX_HANDOVER = 64 * 1024  # request head and address of one hand-over


def frame(kind: bytes, conn_id: int, body: bytes = b"") -> bytes:
    return _HEAD.pack(len(body) + 5, kind, conn_id) + body


def close_frame(conn_id: int, code: int, reason: str) -> bytes:
    return frame(CLOSE, conn_id, _CODE.pack(code) + reason.encode()[:120])


def close_body(body: bytes) -> tuple[int, str]:
    return _CODE.unpack_from(body)[0], body[2:].decode(errors="replace")


def states_frame(items: Iterable[tuple[int, bytes]]) -> bytes:
    """One `STATES` frame of (connection id, newest state or b"")."""
    parts = [b""]
    for conn_id, raw in items:
        parts.append(_ITEM.pack(conn_id, len(raw)))
        parts.append(raw)
    body = b"".join(parts)
    return _LENGTH.pack(len(body) + 1) + STATES + body


def states_items(body: bytes) -> Iterator[tuple[int, bytes]]:
    """The (connection id, state) pairs of a `STATES` frame's body."""
    at, end = 0, len(body)
    while at < end:
        conn_id, size = _ITEM.unpack_from(body, at)
        at += _ITEM.size
        yield conn_id, body[at : at + size]
        at += size


async def read_frame(reader: asyncio.StreamReader) -> tuple[bytes, int, bytes]:
    """(kind, connection id or 0, body) of the next frame; IncompleteReadError at EOF."""
    (length,) = _LENGTH.unpack(await reader.readexactly(_LENGTH.size))
    if not 1 <= length <= MAX_FRAME:
        raise ValueError(f"gateway frame of {length} bytes")
    data = await reader.readexactly(length)
    kind = data[:1]
    if kind == STATES:
        return kind, 0, data[1:]
    return kind, _LENGTH.unpack_from(data, 1)[0], data[5:]


def hand_over(channel: socket.socket, fd: int, peer: str, head: bytes) -> None:
    """Send connection `fd` (its peer address and the bytes read from it) to a gateway;
    raises OSError (BlockingIOError when the gateway is behind)."""
    socket.send_fds(channel, [peer.encode() + b"\0" + head], [fd])


def take_over(channel: socket.socket) -> tuple[socket.socket, str, bytes] | None:
    """The next handed-over connection (as a socket), its peer and head; None at EOF."""
    data, fds, _flags, _addr = socket.recv_fds(channel, MAX_HANDOVER, 1)
    if not data and not fds:
        return None
    peer, _, head = data.partition(b"\0")
    if not fds:
        raise ValueError("a hand-over without a connection")
    return socket.socket(fileno=fds[0]), peer.decode(), head
