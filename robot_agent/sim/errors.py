"""Errors the simulated world raises and its servers turn into protocol error codes."""

from __future__ import annotations


class ArmError(Exception):
    """An arm operation that failed (protocol code `arm_failure`)."""


class Unavailable(Exception):
    """A request the simulator cannot serve here (protocol code `unavailable`)."""
