"""The server's files are private: a 0700 data folder and 0600 files.

The database holds password and token hashes and the fleet's history, the secret key signs
every login, logs name users and robots; no other account on the machine should read them.
`labfleet serve`, `user` and `db` run with umask 077, so every file they create is 0600
and every folder 0700 (SQLite gives its -wal and -shm files the database's mode); at start
the server also narrows what an older version left readable (`make_private`).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from backend.db.backup import BackupError, sqlite_file

PRIVATE_UMASK = 0o077
PRIVATE_DIR = 0o700
PRIVATE_FILE = 0o600


def private_umask() -> None:
    """Files and folders this process creates from now on are its user's alone."""
    os.umask(PRIVATE_UMASK)


def write_private(path: Path, text: str) -> None:
    """Write `text` to a new file only its owner can read (0600 from the first byte)."""
    path.parent.mkdir(mode=PRIVATE_DIR, parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, PRIVATE_FILE)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    path.chmod(PRIVATE_FILE)


def make_private(data_dir: Path, database_url: str) -> None:
    """The data folder 0700 and the files in it 0600, and a SQLite database (with its
    -wal and -shm) 0600 wherever it is."""
    data_dir.mkdir(mode=PRIVATE_DIR, parents=True, exist_ok=True)
    data_dir.chmod(PRIVATE_DIR)
    files = [p for p in data_dir.iterdir() if p.is_file() and not p.is_symlink()]
    with contextlib.suppress(BackupError):  # not a SQLite file: nothing of ours to narrow
        database = sqlite_file(database_url)
        files += [database.with_name(database.name + suffix) for suffix in ("", "-wal", "-shm")]
    for path in files:
        with contextlib.suppress(FileNotFoundError):
            path.chmod(PRIVATE_FILE)
