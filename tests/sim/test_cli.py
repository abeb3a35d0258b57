"""`labfleet sim` as a process: one JSON line with the ports, then serves until SIGTERM."""

from __future__ import annotations

import argparse
import json
import signal
import socket
import subprocess
import sys

import pytest

from maps.io import save_building
from robot_agent.sim.cli import add_sim_commands
from tests.sim.conftest import small_building


def test_sim_process_prints_ports_serves_and_stops_on_sigterm(tmp_path) -> None:
    path = tmp_path / "small.yaml"
    save_building(small_building(), path)
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "robot_agent.sim",
            "--map",
            str(path),
            "--robots",
            "1A,2B",
            "--batteries",
            "90,60",
            "--speed",
            "50",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        info = json.loads(process.stdout.readline())
        assert set(info["robots"]) == {"1A", "2B"}
        # One charger in the map: 2B shares it and parks at the nearest free key point.
        assert info["robots"]["1A"]["start"] == "ch2" and info["robots"]["2B"]["charger"] == "ch_2a"
        assert info["robots"]["2B"]["start"] == "k2a"
        assert set(info["elevators"]) == {"E1"}
        with socket.create_connection(("127.0.0.1", info["robots"]["2B"]["port"]), timeout=5) as s:
            s.sendall(b"POWER\n")
            words = s.makefile().readline().split()
            assert words[:2] == ["OK", "POWER"] and 59.0 < float(words[2]) <= 60.0
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=10) == 0
    finally:
        if process.poll() is None:
            process.kill()


def test_sim_refuses_an_unknown_charger(tmp_path) -> None:
    path = tmp_path / "small.yaml"
    save_building(small_building(), path)
    result = subprocess.run(
        [sys.executable, "-m", "robot_agent.sim", "--map", str(path), "--chargers", "nope"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 2 and "nope" in result.stderr


def test_bad_vda5050_options_are_named_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser(prog="labfleet")
    add_sim_commands(parser.add_subparsers(dest="command", required=True))
    for options, problem in (
        (["--vda5050", "V1", "--vda5050-broker", "http://x"], "expected mqtt://host"),
        (["--vda5050", "V1", "--vda5050-batteries", "120"], "--vda5050-batteries"),
        (["--vda5050", "V1", "--vda5050-chargers", "ch_2a,ch_2b"], "more values than vehicles"),
        (["--vda5050", "V1", "--vda5050-chargers", "nowhere"], "no charger station 'nowhere'"),
    ):
        args = parser.parse_args(["sim", "--robots", "1A", *options])
        assert args.func(args) == 2
        assert problem in capsys.readouterr().err
