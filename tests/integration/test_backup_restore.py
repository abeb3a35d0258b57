"""Back up a running server under load, restore into a new one: the jobs are there."""

from __future__ import annotations

import os
import subprocess
import threading
import time
from pathlib import Path

import pytest

from labfleet_cli.stack import LABFLEET, Stack

pytestmark = pytest.mark.alone  # see Makefile: run with nothing beside it


def labfleet_db(stack: Stack, *argv: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, **stack.server_env()}
    return subprocess.run(
        [*LABFLEET, "db", *argv], env=env, capture_output=True, text=True, timeout=120
    )


def all_job_ids(stack: Stack) -> set[int]:
    """Every job's id, page by page through GET /jobs."""
    ids: set[int] = set()
    while page := stack.api("GET", f"/jobs?limit=1000&offset={len(ids)}"):
        ids |= {j["id"] for j in page}
    return ids


def test_backup_during_load_then_restore_keeps_every_acknowledged_job(tmp_path: Path) -> None:
    backup_file = tmp_path / "labfleet-backup.db"
    acked: list[tuple[float, int]] = []  # (time the 201 came, job id)
    with Stack(tmp_path / "live") as live:
        live.env["LABFLEET_LIVE_VIEW_ENABLED"] = "false"
        live.start_server()
        token = live.admin_token()
        stop = threading.Event()

        def submit() -> None:
            while not stop.is_set():
                job = live.api(
                    "POST",
                    "/jobs",
                    {"source": "st_sample_prep", "destination": "st_sealer"},
                    token=token,
                )
                acked.append((time.monotonic(), job["id"]))

        writers = [threading.Thread(target=submit) for _ in range(3)]
        for writer in writers:
            writer.start()
        try:
            time.sleep(2.0)
            started = time.monotonic()
            result = labfleet_db(live, "backup", str(backup_file))
            time.sleep(1.0)  # the load goes on after the backup
        finally:
            stop.set()
            for writer in writers:
                writer.join()
        assert result.returncode == 0, result.stderr
        before = [job_id for at, job_id in acked if at < started]
        assert len(before) >= 10 and len(acked) > len(before)

    with Stack(tmp_path / "restored") as restored:
        restored.env["LABFLEET_LIVE_VIEW_ENABLED"] = "false"
        result = labfleet_db(restored, "restore", str(backup_file))
        assert result.returncode == 0, result.stderr
        restored.start_server()
        jobs = all_job_ids(restored)
        assert set(before) <= jobs  # every job acknowledged before the backup began
        assert jobs <= {job_id for _, job_id in acked}
        assert restored.api("GET", f"/jobs/{before[-1]}")["status"] == "queued"
