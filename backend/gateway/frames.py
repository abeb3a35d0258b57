"""Websocket frames after the handshake (RFC 6455, section 5), as the gateway reads them.

websockets' sans-I/O protocol, which answers the gateway's handshakes, parses a frame in
~6 µs of generator steps; at 10,000 frames a second that was the gateway's largest cost.
Robots send small, unfragmented, masked text frames without extensions: this reader parses
those (and every other valid frame) with a few slices, and refuses what a server must
refuse: unmasked frames, reserved bits, fragmented or long control frames, oversized ones.
"""

from __future__ import annotations

import struct

try:
    from websockets.speedups import apply_mask
except ImportError:  # pragma: no cover - the C extension is in websockets' wheels
    from websockets.utils import apply_mask

CONT, TEXT, BINARY, CLOSE, PING, PONG = 0x0, 0x1, 0x2, 0x8, 0x9, 0xA
CLOSE_PROTOCOL_ERROR = 1002
CLOSE_TOO_BIG = 1009
_U16 = struct.Struct("!H")
_U64 = struct.Struct("!Q")


class FrameError(Exception):
    """The peer broke the protocol: close with `code` (1002 or 1009) and `reason`."""

    def __init__(self, code: int, reason: str) -> None:
        super().__init__(reason)
        self.code = code
        self.reason = reason


class FrameReader:
    """Frames of one client, from the bytes as they arrive."""

    def __init__(self, max_size: int) -> None:
        self.max_size = max_size
        self._buffer = bytearray()

    def feed(self, data: bytes) -> list[tuple[int, bool, bytes]]:
        """The (opcode, fin, unmasked payload) of each frame completed by `data`."""
        buffer = self._buffer
        buffer += data
        frames: list[tuple[int, bool, bytes]] = []
        at, size = 0, len(buffer)
        view = memoryview(buffer)
        try:
            while size - at >= 2:
                first, second = buffer[at], buffer[at + 1]
                if first & 0x70:
                    raise FrameError(CLOSE_PROTOCOL_ERROR, "reserved bits set")
                if not second & 0x80:
                    raise FrameError(CLOSE_PROTOCOL_ERROR, "a client's frame must be masked")
                length, head = second & 0x7F, 2
                if length == 126:
                    if size - at < 4:
                        break
                    length, head = _U16.unpack_from(buffer, at + 2)[0], 4
                elif length == 127:
                    if size - at < 10:
                        break
                    length, head = _U64.unpack_from(buffer, at + 2)[0], 10
                opcode, fin = first & 0x0F, bool(first & 0x80)
                if length > self.max_size:
                    raise FrameError(CLOSE_TOO_BIG, f"frame of {length} bytes")
                if opcode >= CLOSE and (length > 125 or not fin):
                    raise FrameError(CLOSE_PROTOCOL_ERROR, "bad control frame")
                if opcode not in (CONT, TEXT, BINARY, CLOSE, PING, PONG):
                    raise FrameError(CLOSE_PROTOCOL_ERROR, f"unknown opcode {opcode}")
                start = at + head + 4
                end = start + length
                if end > size:
                    break
                mask = bytes(view[at + head : start])
                frames.append((opcode, fin, apply_mask(view[start:end], mask)))
                at = end
        finally:
            view.release()
            del buffer[:at]
        return frames


def encode(opcode: int, payload: bytes) -> bytes:
    """A server's (unmasked, final) frame."""
    size = len(payload)
    if size < 126:
        head = bytes((0x80 | opcode, size))
    elif size < 65536:
        head = bytes((0x80 | opcode, 126)) + _U16.pack(size)
    else:
        head = bytes((0x80 | opcode, 127)) + _U64.pack(size)
    return head + payload


def close_payload(code: int, reason: str) -> bytes:
    return _U16.pack(code) + reason.encode()[:123]
