"""A TCP line server: one request line in, one reply out, in order, never crashing.

The conventions of docs/rmc-protocol.md shared by the robot (RMC), elevator (AEC) and door
controllers: UTF-8 lines of at most 4096 bytes ending in `\\n`; a malformed or overlong
request gets `ERR bad_request ...` and the connection stays open.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Awaitable, Callable

MAX_LINE = 4096

log = logging.getLogger(__name__)

# A handler gets the request's words and returns the reply: a line, or raw bytes (frames).
Handler = Callable[[list[str]], Awaitable[str | bytes]]


class BadRequest(ValueError):
    """A request that does not parse; the message says what is wrong."""


class Connections:
    """Open connections of a set of servers, so that closing the world closes them too."""

    def __init__(self) -> None:
        self.writers: set[asyncio.StreamWriter] = set()

    def close_all(self) -> None:
        for writer in list(self.writers):
            writer.close()


async def serve_lines(
    handler: Handler, host: str, port: int, connections: Connections
) -> asyncio.Server:
    """Start a server on (host, port) that answers each line with `handler`'s reply."""

    async def client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        connections.writers.add(writer)
        try:
            while True:
                try:
                    raw = await reader.readuntil(b"\n")
                except asyncio.IncompleteReadError:
                    return  # the client went away
                except asyncio.LimitOverrunError:
                    await _discard_line(reader)
                    writer.write(f"ERR bad_request line longer than {MAX_LINE} bytes\n".encode())
                    await writer.drain()
                    continue
                reply = await _answer(handler, raw)
                writer.write(reply if isinstance(reply, bytes) else (reply + "\n").encode())
                await writer.drain()
        except (ConnectionError, EOFError, asyncio.CancelledError):
            return
        finally:
            connections.writers.discard(writer)
            with contextlib.suppress(Exception):
                writer.close()

    return await asyncio.start_server(client, host, port, limit=MAX_LINE)


async def _discard_line(reader: asyncio.StreamReader) -> None:
    """Drop buffered input up to and including the next newline."""
    while True:
        try:
            await reader.readuntil(b"\n")
            return
        except asyncio.LimitOverrunError as exc:
            await reader.readexactly(exc.consumed)


async def _answer(handler: Handler, raw: bytes) -> str | bytes:
    try:
        text = raw.decode("utf-8").strip()
    except UnicodeDecodeError:
        return "ERR bad_request not UTF-8"
    words = text.split()
    if not words:
        return "ERR bad_request empty request"
    try:
        return await handler(words)
    except BadRequest as exc:
        return f"ERR bad_request {exc}"
    except asyncio.CancelledError:
        raise
    except Exception as exc:  # a bug must not take the robot down: report it, keep serving
        log.exception("request %r failed", text[:80])
        return f"ERR internal {type(exc).__name__}: {exc}"


def number(word: str, what: str) -> float:
    """A finite float from a request word, else BadRequest naming `what`."""
    try:
        value = float(word)
    except ValueError:
        raise BadRequest(f"{what} is not a number: {word[:20]!r}") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise BadRequest(f"{what} is not finite")
    return value


def arity(words: list[str], n: int, usage: str) -> None:
    """BadRequest unless the request has exactly `n` arguments."""
    if len(words) - 1 != n:
        raise BadRequest(f"usage: {usage}")
