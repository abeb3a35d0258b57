"""The one way the system reads a map file or measurement sheet it did not write itself.

REST uploads (`POST /map/import`, `PUT /map`, `POST /map/sheet`), `labfleet map ...` and the
server's first-start map all come here. Each read runs in a worker process with a wall-clock
limit and an address-space limit (`resource.setrlimit` in the child), on top of the caps
`maps.io` and `maps.sheets` check before parsing (`maps.limits`). A read over a limit raises
FileRefused naming it; the caller's process never holds the file's expansion, and a server
calls these from a thread, never on its event loop.

A worker is a fresh interpreter (`python -m maps.safe_load`): it shares no memory, threads
or file descriptors with the server, and imports nothing of the caller's `__main__`. It
imports the readers, then limits itself, then reads one pickled call from stdin and writes
the pickled outcome to stdout.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
import pickle
import resource
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

from maps.limits import FileRefused, Limits
from maps.model import Building

T = TypeVar("T")

# At most this many workers at once; a further read waits for one (reads are rare and
# map editors few, but one upload loop must not start hundreds of workers).
_slots = threading.BoundedSemaphore(2)


def _address_space_bytes() -> int:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[0]) * resource.getpagesize()


def _worker_main() -> None:
    """The worker: import the readers, set the limits, run one call, send its outcome."""
    import maps.io
    import maps.sheets
    import maps.validation  # noqa: F401 - imported before the limits are set

    fn, args, limits = pickle.load(sys.stdin.buffer)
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
        data = pickle.dumps(outcome)
    except MemoryError:
        data = pickle.dumps(("memory", None))
    except Exception as exc:  # a value or exception that does not pickle
        data = pickle.dumps(("error", RuntimeError(f"worker result not sendable: {exc!r}")))
    sys.stdout.buffer.write(data)
    sys.stdout.buffer.flush()


def _worker_env() -> dict[str, str]:
    """The caller's environment, with its import path (so the worker finds these modules)."""
    paths = [p for p in sys.path if p and os.path.isdir(p)]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(paths), "OPENBLAS_NUM_THREADS": "1"}


def run_limited(fn: Callable[..., T], *args: Any, limits: Limits = Limits()) -> T:
    """`fn(*args)` in a worker process limited by `limits`; its result or its exception.

    `fn` must be importable by name (a module-level function). Raises FileRefused when the
    worker takes longer than `limits.time_limit_s` (it is killed) or runs out of its
    `limits.memory_limit_mb`.
    """
    deadline = time.monotonic() + limits.time_limit_s
    if not _slots.acquire(timeout=limits.time_limit_s):
        raise FileRefused("the server is busy reading other files; try again")
    try:
        worker = subprocess.Popen(
            [sys.executable, "-m", "maps.safe_load"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=_worker_env(),
        )
        try:
            out, err = worker.communicate(
                pickle.dumps((fn, args, limits)), timeout=max(0.0, deadline - time.monotonic())
            )
        except subprocess.TimeoutExpired:
            worker.kill()
            worker.communicate()
            raise FileRefused(
                f"reading the file took longer than {limits.time_limit_s:g} s"
            ) from None
    finally:
        _slots.release()
    if not out:
        if worker.returncode < 0 or b"MemoryError" in err:
            raise FileRefused(
                f"reading the file needs more than {limits.memory_limit_mb} MB of memory"
            )
        tail = err.decode(errors="replace").strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"map reader exited with {worker.returncode}: {tail[0]}")
    kind, value = pickle.loads(out)
    if kind == "ok":
        return value  # type: ignore[no-any-return]
    if kind == "memory":
        raise FileRefused(f"reading the file needs more than {limits.memory_limit_mb} MB of memory")
    raise value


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


if __name__ == "__main__":
    _worker_main()
