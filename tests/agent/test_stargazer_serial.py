"""The StarGazer on a serial port (issue 22, item 3): frames cut from a byte stream, and the
reader on a real pseudo-terminal that the test writes real sensor lines into."""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from labfleet_cli.main import main
from maps.index import BuildingIndex
from robot_agent.localization import Localizer, reading_for_pose
from robot_agent.settings import AgentSettings
from robot_agent.stargazer import DEAD_ZONE, format_line
from robot_agent.stargazer_serial import MAX_FRAME_BYTES, Cut, FrameCutter, SerialStarGazer
from tests.serial_cable import SerialCable
from tests.sim.conftest import small_building

ONE = "~^I201|+10.00|+5.00|-3.00|240.00`"
TWO = "~^2I202|-80.00|+12.00|+4.00|240.00|I201|+10.00|+105.00|-3.00|240.00`"


def frames(cuts: list[Cut]) -> list[str]:
    return [c.text for c in cuts if c.problem is None]


def problems(cuts: list[Cut]) -> list[str]:
    return [c.problem for c in cuts if c.problem is not None]


# ------------------------------------------------------------------ cutting frames


def test_a_frame_split_across_reads_is_put_together() -> None:
    cutter = FrameCutter()
    stream = (ONE + TWO + DEAD_ZONE).encode()
    cuts: list[Cut] = []
    for k in range(0, len(stream), 7):  # 7 bytes a read: every frame arrives in pieces
        cuts += cutter.feed(stream[k : k + 7])
    assert frames(cuts) == [ONE, TWO, DEAD_ZONE]
    assert problems(cuts) == []


def test_line_ends_between_frames_are_skipped_and_noise_is_garbage() -> None:
    cutter = FrameCutter()
    cuts = cutter.feed(f"{ONE}\r\n\x00\xff#garbled#\r\n{TWO}\n".encode("latin-1"))
    assert frames(cuts) == [ONE, TWO]
    assert problems(cuts) == ["bytes outside a frame"]


def test_a_frame_cut_short_is_garbage_and_the_next_frame_still_counts() -> None:
    cutter = FrameCutter()
    cuts = cutter.feed(f"~^I201|+10.0{ONE}~^I202|+1\r\n{TWO}~^I2".encode())
    assert frames(cuts) == [ONE, TWO]
    assert problems(cuts) == ["cut short by the next frame", "cut short by a line end"]
    assert problems(cutter.flush()) == ["cut short when the port closed"]


def test_an_overlong_frame_is_dropped_up_to_the_next_frame() -> None:
    cutter = FrameCutter()
    cuts = cutter.feed(b"~^I201|" + b"7" * (2 * MAX_FRAME_BYTES) + ONE.encode())
    assert frames(cuts) == [ONE]
    assert problems(cuts) == [f"longer than {MAX_FRAME_BYTES} bytes"]


# ------------------------------------------------------------------ the reader on a pty


def run(coro):
    return asyncio.run(coro)


async def until(condition: Callable[[], object], what: str, timeout: float = 15.0) -> None:
    """Poll `condition` (the reader thread changes state at its own pace)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout} s: {what}")
        await asyncio.sleep(0.02)


async def next_line(sensor: SerialStarGazer, cable: SerialCable, *pieces: str) -> str | None:
    """The line the reader hands over when `pieces` are written, one read apart, after it
    started waiting (as bytes trickle in at 9600 baud)."""
    waiting = asyncio.create_task(sensor.stargazer_line(timeout=15.0))
    await until(lambda: sensor._waiters, "the reader waits for a line")
    for piece in pieces:
        assert cable.write(piece) == len(piece.encode())
        await asyncio.sleep(0.05)
    return await waiting


def test_lines_written_into_the_pty_reach_a_pose(tmp_path: Path) -> None:
    """Noise, a partial line, then a multi-ID line in two pieces: the reader hands over the
    whole line, counts the garbage, and the localization places the robot where the line
    says (eqs. 5-7), on the nearer landmark."""
    index = BuildingIndex(small_building())
    near, far = index.landmark(202), index.landmark(201)
    assert near is not None and far is not None
    # The robot at (2.3, 0.2) on floor 2, heading 30 degrees; 202 overhead, 201 farther.
    line = format_line(
        [reading_for_pose(far, 2.3, 0.2, 30.0), reading_for_pose(near, 2.3, 0.2, 30.0)]
    )
    assert line.startswith("~^2I201|")

    async def scenario() -> str | None:
        with SerialCable(tmp_path / "stargazer") as cable:
            cable.plug()
            async with SerialStarGazer(str(cable.path), silence_s=30.0) as sensor:
                await until(lambda: sensor.link == "connected", "the port is open")
                got = await next_line(sensor, cable, "#noise#\r\n~^I20\r\n" + line[:9], line[9:])
                await until(lambda: sensor.garbage_lines == 2, "both garbage pieces counted")
                assert sensor.last_problem == "cut short by a line end"
                assert sensor.lines == 1
                return got

    got = run(scenario())
    assert got == line
    result = Localizer(index).update(got)
    assert result.status == "ok" and result.pose is not None
    assert (result.pose.floor, result.pose.landmark) == (2, 202)
    assert math.hypot(result.pose.x - 2.3, result.pose.y - 0.2) < 1e-3
    assert result.pose.theta == pytest.approx(30.0, abs=0.01)


def test_garbage_frames_are_counted_logged_and_never_handed_over(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    bad = [
        "~^I12|+1x.20|-4.1|3.5|240.00`",  # not numeric
        "~^3I12|+1.00|+2.00|-3.00|240.00`",  # the count does not match the fields
        "~!CalcStop`",  # a reply to a command nobody sent
    ]

    async def scenario() -> None:
        with SerialCable(tmp_path / "stargazer") as cable:
            cable.plug()
            async with SerialStarGazer(str(cable.path), silence_s=30.0) as sensor:
                await until(lambda: sensor.link == "connected", "the port is open")
                assert await next_line(sensor, cable, "".join(bad) + ONE) == ONE
                await until(lambda: sensor.garbage_lines == 3, "three garbage frames counted")
                assert sensor.lines == 1

    with caplog.at_level("WARNING", logger="labfleet.stargazer"):
        run(scenario())
    logged = [r.getMessage() for r in caplog.records if "garbage" in r.getMessage()]
    # The first is logged at once; the rest wait for the next report (rate-limited).
    assert len(logged) == 1 and "non-numeric field" in logged[0], logged


def test_unplug_and_replug_recover_without_a_restart(tmp_path: Path) -> None:
    async def scenario() -> None:
        with SerialCable(tmp_path / "stargazer") as cable:
            cable.plug()
            sensor = SerialStarGazer(str(cable.path), silence_s=30.0, reopen_max_s=0.2)
            async with sensor:
                await until(lambda: sensor.link == "connected", "the port is open")
                assert await next_line(sensor, cable, ONE) == ONE

                cable.unplug()
                await until(lambda: sensor.link == "disconnected", "the loss is seen")
                assert sensor.disconnects == 1
                assert await sensor.stargazer_line(timeout=0.3) is None  # no line, no hang

                cable.plug()  # a new pty behind the same path
                await until(lambda: sensor.link == "connected", "the new port is opened")
                assert await next_line(sensor, cable, TWO) == TWO
                assert sensor.disconnects == 1

    run(scenario())


def test_a_port_that_is_missing_at_start_is_opened_when_it_appears(tmp_path: Path) -> None:
    async def scenario() -> None:
        with SerialCable(tmp_path / "stargazer") as cable:
            sensor = SerialStarGazer(str(cable.path), silence_s=30.0, reopen_max_s=0.2)
            async with sensor:
                await asyncio.sleep(0.3)
                assert sensor.link == "disconnected"
                cable.plug()
                await until(lambda: sensor.link == "connected", "the port is opened")
                assert await next_line(sensor, cable, DEAD_ZONE) == DEAD_ZONE

    run(scenario())


def test_an_open_port_that_sends_nothing_is_silent(tmp_path: Path) -> None:
    async def scenario() -> None:
        with SerialCable(tmp_path / "stargazer") as cable:
            cable.plug()
            async with SerialStarGazer(str(cable.path), silence_s=0.3) as sensor:
                await until(lambda: sensor.link == "silent", "silence is reported")
                assert await next_line(sensor, cable, ONE) == ONE
                assert sensor.link == "connected"

    run(scenario())


# ------------------------------------------------------------------ the command line


def test_agent_cli_takes_the_serial_port_and_baud(monkeypatch: pytest.MonkeyPatch) -> None:
    ran: list[AgentSettings] = []
    monkeypatch.setattr("robot_agent.agent.run_agent", ran.append)
    main(["agent", "--token", "t", "--stargazer", "/dev/stargazer"])
    assert (ran[0].stargazer_port, ran[0].stargazer_baud) == ("/dev/stargazer", 9600)
    main(["agent", "--token", "t", "--stargazer", "/dev/ttyUSB1", "--stargazer-baud", "19200"])
    assert (ran[1].stargazer_port, ran[1].stargazer_baud) == ("/dev/ttyUSB1", 19200)
    main(["agent", "--token", "t"])
    assert ran[2].stargazer_port is None  # the lines come from the RMC
    with pytest.raises(SystemExit, match="stargazer_baud: Input should be greater than 0"):
        main(["agent", "--token", "t", "--stargazer", "/dev/stargazer", "--stargazer-baud", "0"])
