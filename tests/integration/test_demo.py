"""`labfleet demo` stopped by SIGTERM (kill, a service manager) stops what it started.

Its server, simulator and agents run in sessions of their own, so a signal to the demo
alone reaches none of them: the demo must stop them, or they hold its ports.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from sila2.client import SilaClient

from labfleet_cli.stack import free_ports


def _processes_in(folder: Path) -> list[int]:
    """Pids of the processes whose working directory is `folder` (Linux /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if Path(os.readlink(entry / "cwd")) == folder:
                    found.append(int(entry.name))
            except OSError:  # gone meanwhile, or not ours to read
                continue
    return found


def test_sigterm_stops_the_demo_and_everything_it_started(tmp_path: Path) -> None:
    folder = (tmp_path / "demo").resolve()
    port, live_port, sila_port = free_ports(3)
    demo = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "labfleet_cli.main",
            "demo",
            "--robots",
            "1",
            "--dir",
            str(folder),
            "--port",
            str(port),
            "--live-view-port",
            str(live_port),
            "--sila",
            "--sila-port",
            str(sila_port),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,  # so that the signal below reaches the demo alone
    )
    assert demo.stdout is not None
    output = b""
    deadline = time.monotonic() + 120
    while b"LabFleet is running" not in output and time.monotonic() < deadline:
        line = demo.stdout.readline()
        assert line, f"the demo exited early: {output.decode()}"
        output += line
    assert b"LabFleet is running" in output, output.decode()
    started = _processes_in(folder)
    assert len(started) >= 4, "server, simulator, agent and SiLA server run in the demo's folder"
    with SilaClient("127.0.0.1", sila_port, insecure=True) as sila:  # --sila
        assert sila.SiLAService.ServerName.get() == "LabFleet"
        assert "st_sample_prep" in {s.Id for s in sila.TransportService.Stations.get()}

    demo.send_signal(signal.SIGTERM)
    assert demo.wait(60) == 0
    assert b"stopped" in demo.stdout.read()
    assert _processes_in(folder) == []
    for freed in (port, live_port, sila_port):  # a new demo can listen there (as servers do, past
        with socket.socket() as s:  # the closed connections' TIME_WAIT)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(("127.0.0.1", freed))
            s.listen()


def test_a_demo_on_a_port_in_use_says_so_and_starts_nothing(tmp_path: Path) -> None:
    folder = (tmp_path / "demo").resolve()
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        (live_port,) = free_ports(1)
        args = ["--dir", str(folder), "--port", str(port), "--live-view-port", str(live_port)]
        done = subprocess.run(
            [sys.executable, "-m", "labfleet_cli.main", "demo", "--robots", "1", *args],
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert done.returncode == 2
    assert f"port {port} is in use" in done.stderr and "--port" in done.stderr
    assert not folder.exists() and _processes_in(folder) == []
