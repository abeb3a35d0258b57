"""Watching a real server while a test attacks it: /health latency and memory."""

from __future__ import annotations

import os
import threading
import time
import urllib.request
from pathlib import Path

PAGE = os.sysconf("SC_PAGE_SIZE")


def group_rss_mb(pgid: int) -> float:
    """Resident memory of every process in process group `pgid` (a server and its workers)."""
    total = 0
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[2]) != pgid:
                continue
            total += int(Path(f"/proc/{entry}/statm").read_text().split()[1]) * PAGE
        except (OSError, IndexError, ValueError):
            continue
    return total / 1e6


def peak_rss_mb(pid: int) -> float:
    """The high-water mark of one process's resident memory (VmHWM), MB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise LookupError("no VmHWM")


class HealthProbe(threading.Thread):
    """Calls GET /health every `interval` s until stopped; records latencies and failures.

    Also samples the resident memory of process group `pgid` (when given) at each call.
    """

    def __init__(self, base_url: str, pgid: int | None = None, interval: float = 0.05) -> None:
        super().__init__(daemon=True)
        self.url = base_url + "/api/v1/health"
        self.pgid, self.interval = pgid, interval
        self.latencies: list[float] = []
        self.failures = 0
        self.peak_mb = 0.0
        self.stopped = threading.Event()

    def run(self) -> None:
        while not self.stopped.is_set():
            if self.pgid is not None:
                self.peak_mb = max(self.peak_mb, group_rss_mb(self.pgid))
            start = time.perf_counter()
            try:
                with urllib.request.urlopen(self.url, timeout=5) as response:
                    response.read()
                self.latencies.append(time.perf_counter() - start)
            except OSError:
                self.failures += 1
            self.stopped.wait(self.interval)

    def stop(self) -> HealthProbe:
        self.stopped.set()
        self.join(10)
        return self

    def p99(self) -> float:
        ordered = sorted(self.latencies)
        return ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))] if ordered else float("inf")

    def __enter__(self) -> HealthProbe:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
