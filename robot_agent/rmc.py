"""Clients for the robot's RMC server and the elevator and door controllers (TCP lines).

docs/rmc-protocol.md is the contract. Every client sends one request at a time per
connection (a lock), raises `RmcError(code, message)` on an `ERR` reply and
`RmcConnectionError` when the connection is lost. `RmcClient.stop()` uses a second
connection, so that it can interrupt a `move` in flight on the first.
"""

from __future__ import annotations

import asyncio
import contextlib
from dataclasses import dataclass

MAX_LINE = 4096


class RmcError(Exception):
    """An `ERR <code> <message>` reply."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(f"{code}: {message}" if message else code)
        self.code = code
        self.message = message


class RmcConnectionError(ConnectionError):
    """The connection was lost or could not be made."""


@dataclass(frozen=True, slots=True)
class PowerReading:
    main: float  # percent
    aux: float
    charging: bool


@dataclass(frozen=True, slots=True)
class TruePose:
    x: float
    y: float
    theta: float
    floor: int


@dataclass(frozen=True, slots=True)
class ElevatorStatus:
    floor: int
    door: str  # open | closed | opening | closing
    moving: bool


@dataclass(frozen=True, slots=True)
class Occupants:
    max_ever: int
    inside: tuple[str, ...]


class LineConnection:
    """One TCP connection speaking request/reply lines, one request at a time."""

    def __init__(self) -> None:
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None
        self._lock = asyncio.Lock()

    @property
    def connected(self) -> bool:
        return self._writer is not None and not self._writer.is_closing()

    async def connect(self, host: str, port: int, timeout: float = 5.0) -> None:
        """Open the connection (closing any previous one)."""
        await self.close()
        try:
            self._reader, self._writer = await asyncio.wait_for(
                asyncio.open_connection(host, port, limit=1 << 24), timeout
            )
        except (OSError, TimeoutError) as exc:
            raise RmcConnectionError(f"cannot connect to {host}:{port}: {exc}") from exc

    async def close(self) -> None:
        writer, self._reader, self._writer = self._writer, None, None
        if writer is not None:
            writer.close()
            with contextlib.suppress(Exception):
                await writer.wait_closed()

    async def request(self, line: str) -> str:
        """Send one request line; return the reply without `OK ` (RmcError on `ERR`)."""
        async with self._lock:
            return await self._exchange(line)

    async def request_with_payload(self, line: str) -> tuple[str, list[bytes]]:
        """A request whose reply lines `OK <WORD> <n>` are each followed by n bytes (CAMERA)."""
        async with self._lock:
            payloads: list[bytes] = []
            reply = await self._exchange(line)
            # `reply` is the first header; read its payload, then the second header + payload.
            reader = self._reader
            assert reader is not None
            try:
                payloads.append(await reader.readexactly(int(reply.split()[-1])))
                second = await self._read_line()
                payloads.append(await reader.readexactly(int(second.split()[-1])))
            except (asyncio.IncompleteReadError, ConnectionError) as exc:
                await self.close()
                raise RmcConnectionError(f"connection lost reading a frame: {exc}") from exc
            except asyncio.CancelledError:
                await self.close()
                raise
            return reply, payloads

    async def _exchange(self, line: str) -> str:
        if self._writer is None:
            raise RmcConnectionError("not connected")
        if "\n" in line or len(line) >= MAX_LINE:
            raise ValueError("a request is one line shorter than 4096 bytes")
        try:
            self._writer.write(line.encode() + b"\n")
            await self._writer.drain()
            reply = await self._read_line()
        except asyncio.CancelledError:
            # The reply would arrive later and be taken for the next request's: drop the line.
            await self.close()
            raise
        if reply.startswith("OK"):
            return reply[3:] if reply.startswith("OK ") else ""
        if reply.startswith("ERR"):
            words = reply.split(" ", 2)
            code = words[1] if len(words) > 1 else "unknown"
            raise RmcError(code, words[2] if len(words) > 2 else "")
        raise RmcError("bad_reply", reply[:80])

    async def _read_line(self) -> str:
        if self._reader is None:
            raise RmcConnectionError("not connected")
        try:
            raw = await self._reader.readuntil(b"\n")
        except (asyncio.IncompleteReadError, ConnectionError) as exc:
            await self.close()
            raise RmcConnectionError(f"connection lost: {exc}") from exc
        return raw.decode("utf-8", errors="replace").rstrip("\r\n")


def _word(reply: str, index: int) -> str:
    words = reply.split()
    if len(words) <= index:
        raise RmcError("bad_reply", reply[:80])
    return words[index]


class RmcClient:
    """The agent's side of the RMC protocol for one robot."""

    def __init__(self) -> None:
        self._main = LineConnection()
        self._control = LineConnection()  # for STOP while a motion runs on _main
        self._address: tuple[str, int] | None = None

    async def connect(self, host: str, port: int, timeout: float = 5.0) -> None:
        """Connect to the robot's RMC server (the STOP connection opens on first use)."""
        self._address = (host, port)
        await self._main.connect(host, port, timeout)

    async def close(self) -> None:
        await self._main.close()
        await self._control.close()

    async def __aenter__(self) -> RmcClient:
        return self

    async def __aexit__(self, *_exc: object) -> None:
        await self.close()

    async def ping(self) -> None:
        await self._main.request("PING")

    async def move(self, metres: float, speed: float) -> float:
        """Drive straight (negative: backwards); returns the odometry metres driven.

        RmcError("blocked", "<metres> by ...") when a closed door or wall stopped it.
        """
        reply = await self._main.request(f"MOVE {metres:.4f} {speed:.4f}")
        return float(_word(reply, 1))

    async def clock(self) -> float:
        """The robot's monotonic clock in seconds (world seconds on the simulator)."""
        return float(_word(await self._main.request("TIME"), 1))

    async def sleep(self, seconds: float, poll_s: float = 0.02) -> None:
        """Wait `seconds` on the robot's clock (world seconds on the simulator)."""
        until = await self.clock() + seconds
        while await self.clock() < until:
            await asyncio.sleep(poll_s)

    async def rotate(self, degrees: float) -> float:
        """Turn in place (counter-clockwise positive); returns the degrees turned."""
        reply = await self._main.request(f"ROTATE {degrees:.3f}")
        return float(_word(reply, 1))

    async def stop(self) -> None:
        """Stop now, on the second connection; a move/rotate in flight returns early."""
        if not self._control.connected:
            if self._address is None:
                raise RmcConnectionError("not connected")
            await self._control.connect(*self._address)
        await self._control.request("STOP")

    async def stargazer_line(self) -> str:
        """The raw StarGazer line (parse with robot_agent.stargazer.parse_line)."""
        return await self._main.request("SGM")

    async def sonar(self) -> float:
        """Front ultrasonic range, metres from the robot's front."""
        return float(_word(await self._main.request("SONAR"), 1))

    async def power(self) -> PowerReading:
        reply = await self._main.request("POWER")
        return PowerReading(float(_word(reply, 1)), float(_word(reply, 2)), _word(reply, 3) == "1")

    async def grasp(self) -> None:
        await self._main.request("GRASP")

    async def place(self) -> None:
        await self._main.request("PLACE")

    async def gripper(self) -> bool:
        """Whether the gripper holds a plate (the arm knows it; survives an agent restart)."""
        return _word(await self._main.request("GRIPPER"), 1) == "1"

    async def arm_press(self, x: float, y: float, z: float) -> None:
        """Press at an arm-frame point (metres; x forward, y left, z up from the floor)."""
        await self._main.request(f"ARM PRESS {x:.4f} {y:.4f} {z:.4f}")

    async def camera(self, name: str) -> tuple[bytes, bytes]:
        """(PNG bytes, .npy depth bytes) of the arm camera's `entry` or `panel` view."""
        _reply, (png, npy) = await self._main.request_with_payload(f"CAMERA {name}")
        return png, npy

    async def truth(self) -> TruePose:
        """Simulator only: the ground-truth pose (building frame)."""
        reply = await self._main.request("TRUTH")
        return TruePose(
            float(_word(reply, 1)),
            float(_word(reply, 2)),
            float(_word(reply, 3)),
            int(_word(reply, 4)),
        )

    async def raw(self, line: str) -> str:
        """Send any request line; the reply after `OK ` (for tools and tests)."""
        return await self._main.request(line)


class ControllerClient:
    """One line connection to a building controller (elevator or door)."""

    def __init__(self) -> None:
        self._conn = LineConnection()

    async def connect(self, host: str, port: int, timeout: float = 5.0) -> None:
        await self._conn.connect(host, port, timeout)

    async def close(self) -> None:
        await self._conn.close()


class ElevatorControllerClient(ControllerClient):
    """Client of an elevator's automated controller (AEC, paper 3.4)."""

    async def call(self, floor: int) -> None:
        """Call the car to `floor` (as the hall button does)."""
        await self._conn.request(f"CALL {floor}")

    async def goto(self, floor: int) -> None:
        """Send the car to `floor` (as the cabin button does)."""
        await self._conn.request(f"GOTO {floor}")

    async def status(self) -> ElevatorStatus:
        reply = await self._conn.request("STATUS")
        return ElevatorStatus(int(_word(reply, 1)), _word(reply, 2), _word(reply, 3) == "1")

    async def hold(self, seconds: float) -> None:
        """Keep the doors open `seconds` more (opens them when the car stands closed here)."""
        await self._conn.request(f"HOLD {seconds:.2f}")

    async def occupants(self) -> Occupants:
        """Simulator only: most robots ever inside at once, and who is inside now."""
        words = (await self._conn.request("OCCUPANTS")).split()
        if len(words) < 2:
            raise RmcError("bad_reply", " ".join(words))
        return Occupants(int(words[1]), tuple(words[2:]))


class DoorControllerClient(ControllerClient):
    """Client of an automatic door's controller."""

    async def open(self) -> None:
        await self._conn.request("OPEN")

    async def status(self) -> str:
        """open | closed | opening | closing."""
        return _word(await self._conn.request("STATUS"), 1)
