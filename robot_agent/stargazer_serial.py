"""The StarGazer on a serial port of the robot's PC (paper 2: the MFS reads the sensor).

The sensor streams frames at 9600 8N1, about ten a second: ``~^I<id>|a|x|y|z` ``, the
multi-ID ``~^2I..|..` `` or ``~*DeadZone` `` (robot_agent.stargazer parses them). Frames
end with "`", not with a line end; CR and LF between frames (some adapters add them) are
skipped. A reader thread owns the port: it reads the bytes that came, cuts them into frames
(`FrameCutter`), checks each one with the parser and hands the good ones to the event loop,
which never waits on the port.

What a serial link does, and what is done about it (docs/rmc-protocol.md has the list for
the people who wire the robot):
- a frame split across reads (a partial line) is kept until its closing "`";
- noise between frames, a frame cut short by the next `~` or by a line end, a frame longer
  than any reading, and a frame the parser refuses are garbage: counted, logged (the first
  one, then at most every `GARBAGE_LOG_EVERY_S` with the count since), dropped;
- the port fails or vanishes (the USB adapter is unplugged): it is closed, the link reports
  `disconnected`, and the same path is opened again after a backoff that doubles up to
  `stargazer_reopen_max_s`, so a re-plugged adapter (or a udev symlink that now points at
  it) is found without restarting the agent;
- the port stays open and sends nothing (the sensor has no power, its cable is loose): the
  link reports `silent` after `stargazer_silence_s`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import serial

from robot_agent.protocol import StarGazerLink
from robot_agent.settings import AgentSettings
from robot_agent.stargazer import StarGazerLineError, parse_line

log = logging.getLogger("labfleet.stargazer")

# A two-ID reading is about 70 bytes; a frame much longer than that lost its end.
MAX_FRAME_BYTES = 256
GARBAGE_LOG_EVERY_S = 10.0
READ_TIMEOUT_S = 0.1  # how long the reader thread blocks in one read (and so in `close`)
REOPEN_MIN_S = 0.1


@dataclass(frozen=True, slots=True)
class Cut:
    """One piece of the byte stream: a frame, or garbage with what is wrong with it."""

    text: str
    problem: str | None = None


class FrameCutter:
    """Cuts a serial byte stream into StarGazer frames (``~`` ... "`"), across reads."""

    def __init__(self) -> None:
        self._frame = bytearray()  # the frame being received, from its `~`
        self._noise = bytearray()  # bytes between frames that are not line ends
        self._skipping = False  # inside an overlong frame: drop up to the next `~`

    def feed(self, data: bytes) -> list[Cut]:
        cuts: list[Cut] = []
        for byte in data:
            if byte == 0x7E:  # `~` starts a frame, and ends whatever came before it
                if self._frame:
                    cuts.append(self._garbage(self._frame, "cut short by the next frame"))
                self._flush_noise(cuts)
                self._skipping = False
                self._frame = bytearray(b"~")
            elif self._skipping:
                continue
            elif self._frame:
                if byte in b"\r\n":
                    cuts.append(self._garbage(self._frame, "cut short by a line end"))
                    self._frame = bytearray()
                    continue
                self._frame.append(byte)
                if byte == 0x60:  # "`" ends the frame
                    cuts.append(Cut(self._frame.decode("ascii", errors="replace")))
                    self._frame = bytearray()
                elif len(self._frame) > MAX_FRAME_BYTES:
                    cuts.append(self._garbage(self._frame, f"longer than {MAX_FRAME_BYTES} bytes"))
                    self._frame = bytearray()
                    self._skipping = True
            elif byte not in b"\r\n\t ":
                self._noise.append(byte)
                if len(self._noise) > MAX_FRAME_BYTES:
                    self._flush_noise(cuts)
        return cuts

    def flush(self) -> list[Cut]:
        """What is left when the port closes: a partial frame or noise is garbage."""
        cuts: list[Cut] = []
        if self._frame:
            cuts.append(self._garbage(self._frame, "cut short when the port closed"))
            self._frame = bytearray()
        self._flush_noise(cuts)
        self._skipping = False
        return cuts

    def _flush_noise(self, cuts: list[Cut]) -> None:
        if self._noise:
            cuts.append(self._garbage(self._noise, "bytes outside a frame"))
            self._noise = bytearray()

    @staticmethod
    def _garbage(data: bytearray, problem: str) -> Cut:
        return Cut(bytes(data).decode("ascii", errors="replace"), problem)


def checked(cut: Cut) -> Cut:
    """The cut, or garbage naming the parser's complaint when its frame is no reading."""
    if cut.problem is not None:
        return cut
    try:
        parse_line(cut.text)
    except StarGazerLineError as exc:
        return Cut(cut.text, str(exc))
    return cut


class SerialStarGazer:
    """The StarGazer on serial port `port`: `stargazer_line()` as `RmcClient` has it.

    `start()` (on the running loop) starts the reader thread, `close()` ends it. Counters
    for the robot's log and tests: `lines` delivered, `garbage_lines`, `disconnects`.
    """

    def __init__(
        self,
        port: str,
        baud: int = 9600,
        wait_s: float = 1.0,
        silence_s: float = 2.0,
        reopen_max_s: float = 5.0,
    ) -> None:
        self.port = port
        self.baud = baud
        self.wait_s = wait_s
        self.silence_s = silence_s
        self.reopen_max_s = reopen_max_s
        self.lines = 0
        self.garbage_lines = 0
        self.disconnects = 0
        self.last_problem: str | None = None
        # Loop-side state: the reader thread changes it only through `_post`.
        self._open = False
        self._heard_at = 0.0  # monotonic: the port opened or a frame came
        self._waiters: list[asyncio.Future[str]] = []
        self._garbage_logged_at: float | None = None
        self._garbage_unlogged = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @classmethod
    def from_settings(cls, settings: AgentSettings) -> SerialStarGazer:
        assert settings.stargazer_port is not None
        return cls(
            settings.stargazer_port,
            settings.stargazer_baud,
            settings.stargazer_wait_s,
            settings.stargazer_silence_s,
            settings.stargazer_reopen_max_s,
        )

    # ------------------------------------------------------------- the loop's side

    def start(self) -> None:
        """Start reading the port (call on the event loop that reads the lines)."""
        if self._thread is not None:
            return
        self._loop = asyncio.get_running_loop()
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._read_port, name=f"stargazer {self.port}", daemon=True
        )
        self._thread.start()

    async def close(self) -> None:
        """Stop reading and close the port (waits for the thread off the loop)."""
        thread, self._thread = self._thread, None
        self._stop.set()
        if thread is not None:
            await asyncio.to_thread(thread.join, 5.0)
        for waiter in self._waiters:
            waiter.cancel()
        self._waiters.clear()
        self._open = False

    async def __aenter__(self) -> SerialStarGazer:
        self.start()
        return self

    async def __aexit__(self, *_exc: object) -> None:
        await self.close()

    @property
    def link(self) -> StarGazerLink:
        """What the robot's state reports of the sensor."""
        if not self._open:
            return "disconnected"
        if time.monotonic() - self._heard_at > self.silence_s:
            return "silent"
        return "connected"

    async def stargazer_line(self, timeout: float | None = None) -> str | None:
        """The next frame that arrives (so a reading taken after the robot stopped, not one
        from while it drove); None when none comes within `timeout` (default `wait_s`)."""
        assert self._loop is not None, "start() the serial StarGazer first"
        waiter: asyncio.Future[str] = self._loop.create_future()
        self._waiters.append(waiter)
        try:
            async with asyncio.timeout(self.wait_s if timeout is None else timeout):
                return await waiter
        except TimeoutError:
            return None
        finally:
            with contextlib.suppress(ValueError):
                self._waiters.remove(waiter)

    def _opened(self) -> None:
        self._open = True
        self._heard_at = time.monotonic()

    def _closed(self) -> None:
        if self._open:
            self.disconnects += 1
        self._open = False

    def _deliver(self, line: str) -> None:
        self.lines += 1
        self._heard_at = time.monotonic()
        waiters, self._waiters = self._waiters, []
        for waiter in waiters:
            if not waiter.done():
                waiter.set_result(line)

    def _garbage(self, cut: Cut) -> None:
        """Count a garbage frame; log the first, then at most every GARBAGE_LOG_EVERY_S."""
        self.garbage_lines += 1
        self.last_problem = cut.problem
        self._garbage_unlogged += 1
        now = time.monotonic()
        if self._garbage_logged_at is None or now - self._garbage_logged_at >= GARBAGE_LOG_EVERY_S:
            log.warning(
                "StarGazer on %s: %d garbage line(s) ignored, the last %s: %r",
                self.port,
                self._garbage_unlogged,
                cut.problem,
                cut.text[:60],
            )
            self._garbage_logged_at = now
            self._garbage_unlogged = 0

    # ------------------------------------------------------------- the reader thread

    def _post(self, callback: Callable[..., Any], *args: object) -> None:
        """Run `callback(*args)` on the loop; a closed loop ends the thread."""
        assert self._loop is not None
        try:
            self._loop.call_soon_threadsafe(callback, *args)
        except RuntimeError:
            self._stop.set()

    def _read_port(self) -> None:
        """Open the port, read it until it fails, reopen it with backoff; until `close`."""
        delay = REOPEN_MIN_S
        failing_since_logged = False
        while not self._stop.is_set():
            try:
                port = serial.Serial(
                    self.port,
                    self.baud,
                    bytesize=serial.EIGHTBITS,
                    parity=serial.PARITY_NONE,
                    stopbits=serial.STOPBITS_ONE,
                    timeout=READ_TIMEOUT_S,
                )
            except (serial.SerialException, OSError, ValueError) as exc:
                if not failing_since_logged:  # once per outage, not every try
                    log.warning("StarGazer on %s cannot be opened (%s); retrying", self.port, exc)
                    failing_since_logged = True
                self._stop.wait(delay)
                delay = min(delay * 2, self.reopen_max_s)
                continue
            delay, failing_since_logged = REOPEN_MIN_S, False
            log.info("StarGazer on %s open at %d 8N1", self.port, self.baud)
            self._post(self._opened)
            cutter = FrameCutter()
            try:
                while not self._stop.is_set():
                    data = port.read(max(1, port.in_waiting))
                    if data:
                        self._take(cutter.feed(data))
            except (serial.SerialException, OSError) as exc:
                log.warning("StarGazer on %s lost (%s); reopening it", self.port, exc)
            finally:
                self._take(cutter.flush())
                with contextlib.suppress(serial.SerialException, OSError):
                    port.close()
                self._post(self._closed)
            self._stop.wait(delay)

    def _take(self, cuts: list[Cut]) -> None:
        for cut in cuts:
            cut = checked(cut)
            if cut.problem is None:
                self._post(self._deliver, cut.text)
            else:
                self._post(self._garbage, cut)
