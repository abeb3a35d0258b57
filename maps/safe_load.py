"""The one way the system reads a map file or measurement sheet it did not write itself.

REST uploads (`POST /map/import`, `PUT /map`, `POST /map/sheet`), `labfleet map ...` and the
server's first-start map all come here. Each read runs in a worker process with a wall-clock
limit and an address-space limit (`resource.setrlimit` in the child), on top of the caps
`maps.io` and `maps.sheets` check before parsing (`maps.limits`). A read over a limit raises
FileRefused naming it; the caller's process never holds the file's expansion, and a server
calls these from a thread, never on its event loop.

Workers are forked from a small forkserver process (multiprocessing's `forkserver` context)
that has already imported the readers, so a read costs milliseconds, not an interpreter
start, and no worker inherits the server's threads or memory.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import pathlib
import resource
import threading
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any, TypeVar

from maps.limits import FileRefused, Limits
from maps.model import Building

T = TypeVar("T")

_PRELOAD = ["maps.io", "maps.sheets", "maps.validation"]
_context: Any = None
_context_lock = threading.Lock()
# At most this many workers at once; a further read waits for one (reads are rare and
# map editors few, but one upload loop must not fork hundreds of workers).
_slots = threading.BoundedSemaphore(2)


def _get_context() -> Any:
    global _context
    with _context_lock:
        if _context is None:
            context = multiprocessing.get_context("forkserver")
            context.set_forkserver_preload(_PRELOAD)
            _context = context
        return _context


def _address_space_bytes() -> int:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[0]) * resource.getpagesize()


def _child(conn: Connection, fn: Callable[..., Any], args: tuple[Any, ...], limits: Limits) -> None:
    """Runs in the worker: set the limits, call `fn`, send back ("ok", value) or ("error", exc)."""
    with contextlib.suppress(OSError, ValueError):  # not every platform has /proc or RLIMIT_AS
        ceiling = _address_space_bytes() + limits.memory_limit_mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (ceiling, ceiling))
    cpu = int(limits.time_limit_s) + 2  # a backstop should the parent die; it kills us first
    with contextlib.suppress(OSError, ValueError):
        resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 1))
    try:
        outcome: tuple[str, Any] = ("ok", fn(*args))
    except MemoryError:
        outcome = ("memory", None)
    except Exception as exc:
        outcome = ("error", exc)
    try:
        conn.send(outcome)
    except MemoryError:
        conn.send(("memory", None))
    except Exception as exc:  # a value or exception that does not pickle
        conn.send(("error", RuntimeError(f"worker result not sendable: {exc!r}")))
    finally:
        conn.close()


def run_limited(fn: Callable[..., T], *args: Any, limits: Limits = Limits()) -> T:
    """`fn(*args)` in a worker process limited by `limits`; its result or its exception.

    Raises FileRefused when the worker takes longer than `limits.time_limit_s` (it is
    killed) or runs out of its `limits.memory_limit_mb`.
    """
    context = _get_context()
    deadline = time.monotonic() + limits.time_limit_s
    if not _slots.acquire(timeout=limits.time_limit_s):
        raise FileRefused("the server is busy reading other files; try again")
    try:
        receive, send = context.Pipe(duplex=False)
        worker = context.Process(target=_child, args=(send, fn, args, limits), daemon=True)
        worker.start()
        send.close()
        try:
            outcome = _wait(receive, worker, deadline, limits)
        finally:
            receive.close()
            if worker.is_alive():
                worker.kill()
            worker.join(5)
    finally:
        _slots.release()
    kind, value = outcome
    if kind == "ok":
        return value  # type: ignore[no-any-return]
    if kind == "memory":
        raise FileRefused(f"reading the file needs more than {limits.memory_limit_mb} MB of memory")
    raise value


def _wait(receive: Connection, worker: Any, deadline: float, limits: Limits) -> tuple[str, Any]:
    remaining = max(0.0, deadline - time.monotonic())
    if not receive.poll(remaining):
        if worker.is_alive():
            worker.kill()
            raise FileRefused(f"reading the file took longer than {limits.time_limit_s:g} s")
        worker.join(1)
        return ("memory", None) if worker.exitcode else ("error", RuntimeError("no result"))
    try:
        return receive.recv()  # type: ignore[no-any-return]
    except EOFError:  # the worker died before it sent anything (killed at the memory cap)
        worker.join(1)
        return ("memory", None)


# ------------------------------------------------------------ the readers, each in a worker


def load_building_file(path: str | pathlib.Path, limits: Limits = Limits()) -> Building:
    """A map file; raises MapFileError (problems name file, line, field) or FileRefused."""
    from maps.io import load_building

    return run_limited(load_building, str(path), limits, limits=limits)


def check_building_upload(
    content: bytes, limits: Limits = Limits()
) -> tuple[Building | None, list[Any]]:
    """An uploaded map file: the building if it is usable, and every problem.

    Problems are `maps.validation.Problem`s whose element is a field path (`floors.0.name`),
    `line n` (YAML syntax) or `file`. Raises FileRefused over the limits.
    """
    from maps.validation import check_building_text

    return run_limited(check_building_text, content, limits, limits=limits)


def check_building_data(data: Any, limits: Limits = Limits()) -> tuple[Building | None, list[Any]]:
    """A building given as plain data (a JSON body): the building if usable, and every problem."""
    from maps.validation import check_building

    return run_limited(check_building, data, limits=limits)


def read_sheet_upload(content: bytes, filename: str, limits: Limits = Limits()) -> list[Any]:
    """An uploaded measurement sheet's rows; raises SheetError or FileRefused."""
    from maps.sheets import read_sheet_bytes

    return run_limited(read_sheet_bytes, content, filename, limits, limits=limits)


def read_sheet_file(path: str | pathlib.Path, limits: Limits = Limits()) -> list[Any]:
    """A measurement sheet file's rows; raises SheetError or FileRefused."""
    from maps.sheets import read_sheet

    return run_limited(read_sheet, str(path), limits, limits=limits)
