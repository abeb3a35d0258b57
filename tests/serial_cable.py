"""A serial cable for tests: a pseudo-terminal pair in place of the StarGazer's USB adapter.

The agent opens `path`, a symlink to the pty's slave (as udev makes `/dev/stargazer` point
at whichever `/dev/ttyUSB*` the adapter got); the test writes the sensor's bytes into the
master. `unplug()` closes the pty (the agent's reads fail as on a pulled adapter) and
removes the link; `plug()` again makes a new pty behind the same path.
"""

from __future__ import annotations

import contextlib
import os
import random
import socket
import threading
import tty
from pathlib import Path

from maps.index import BuildingIndex
from robot_agent.sim.settings import SimSettings
from robot_agent.sim.stargazer import StarGazerModel


class SerialCable:
    def __init__(self, path: Path) -> None:
        self.path = path
        self._master: int | None = None
        self._slave: int | None = None

    @property
    def plugged(self) -> bool:
        return self._master is not None

    def plug(self) -> str:
        """A new pty behind `path`; returns the slave's device name."""
        self.unplug()
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line editing: bytes pass as on a serial line
        os.set_blocking(master, False)  # a full buffer drops bytes instead of blocking the test
        self._master, self._slave = master, slave
        device = os.ttyname(slave)
        staged = self.path.with_name(self.path.name + ".new")
        with contextlib.suppress(FileNotFoundError):
            staged.unlink()
        staged.symlink_to(device)
        staged.replace(self.path)  # the path is never missing while it changes
        return device

    def unplug(self) -> None:
        """Close the pty (as when the adapter is pulled) and remove the link."""
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    def write(self, data: bytes | str) -> int:
        """Send bytes down the cable; how many went (0 when unplugged or the buffer is full)."""
        if self._master is None:
            return 0
        raw = data.encode() if isinstance(data, str) else data
        try:
            return os.write(self._master, raw)
        except (BlockingIOError, OSError):
            return 0

    def __enter__(self) -> SerialCable:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.unplug()


class SensorOnTheCable(threading.Thread):
    """The StarGazer of a robot simulated in another process, on `cable`: its reading at
    the robot's true pose (the simulator's `TRUTH` over a second RMC connection) about 50
    times a real second, as the sensor on the robot's roof would send it. Single-floor:
    inside an elevator car it reads no cabin landmark."""

    def __init__(self, cable: SerialCable, rmc_port: int, index: BuildingIndex) -> None:
        super().__init__(name="stargazer on the cable", daemon=True)
        self.cable = cable
        self.rmc_port = rmc_port
        self.model = StarGazerModel(index, SimSettings())  # the sensor's noise, no garbage
        self.stopped = threading.Event()

    def run(self) -> None:
        rng = random.Random(5)
        with (
            socket.create_connection(("127.0.0.1", self.rmc_port), timeout=10) as conn,
            conn.makefile("rwb") as rmc,
        ):
            while not self.stopped.wait(0.02):
                rmc.write(b"TRUTH\n")
                rmc.flush()
                _ok, _word, x, y, theta, floor = rmc.readline().split()
                line = self.model.line(int(floor), float(x), float(y), float(theta), rng)
                self.cable.write(line + "\r\n")

    def __enter__(self) -> SensorOnTheCable:
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stopped.set()
        self.join(10)
