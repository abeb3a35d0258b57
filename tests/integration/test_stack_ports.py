"""The test and demo stack draws its server's and live view's ports once, all different."""

from __future__ import annotations

import socket
from pathlib import Path

from labfleet_cli.stack import Stack, free_ports


def test_ports_drawn_together_are_different_and_free() -> None:
    ports = free_ports(64)
    assert len(set(ports)) == 64
    for port in ports[:8]:  # each can be bound right after
        with socket.socket() as s:
            s.bind(("127.0.0.1", port))


def test_a_stack_never_puts_its_live_view_on_the_server_port(tmp_path: Path) -> None:
    for k in range(32):
        stack = Stack(tmp_path / str(k))
        assert stack.port != stack.live_view_port
    chosen = Stack(tmp_path / "chosen", port=18000)
    assert chosen.port == 18000 and chosen.live_view_port not in (0, 18000)
