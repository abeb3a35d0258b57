"""How much of a map file or measurement sheet the system reads before it refuses the file.

A map file or sheet comes from a person (a map editor's upload, a file on the command line)
and may be hostile: a few KB of YAML with anchors expands into millions of landmarks, an XLSX
with one cell at XFD5000 makes a reader allocate 82 million cells, a zipped worksheet inflates
a thousandfold. These caps are checked before the expensive step, and the whole read runs in
a worker process with a time and memory limit (`maps.safe_load`). A refused file raises
FileRefused, which names the cap; the REST API answers 422 and the CLI exits 2.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

MB = 1024 * 1024


@dataclass(frozen=True)
class Limits:
    """Caps on one map file or sheet. The defaults fit a building of thousands of landmarks."""

    max_file_bytes: int = 5 * MB
    max_yaml_depth: int = 32  # a map file nests 7 levels deep
    max_yaml_nodes: int = 200_000  # scalars, mappings and lists; a landmark is 11
    max_sheet_rows: int = 20_000
    max_sheet_columns: int = 64  # the layout has 6
    max_xlsx_members: int = 200  # files inside the XLSX zip
    max_xlsx_uncompressed_bytes: int = 32 * MB
    time_limit_s: float = 20.0  # wall clock for one read, in the worker
    memory_limit_mb: int = 512  # address space the worker may add to what it starts with

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> Limits:
        """Defaults, overridden by `LABFLEET_MAP_<FIELD>` (e.g. `LABFLEET_MAP_TIME_LIMIT_S`)."""
        environ = os.environ if environ is None else environ
        changes: dict[str, object] = {}
        for f in fields(cls):
            raw = environ.get(f"LABFLEET_MAP_{f.name.upper()}")
            if raw is not None:
                changes[f.name] = float(raw) if f.type == "float" else int(raw)
        return replace(cls(), **changes)  # type: ignore[arg-type]


class FileRefused(ValueError):
    """The file is refused before (or while) it is read: it exceeds a cap or is unsafe.

    `line` is the 1-based line of a text file where the refused construct starts, if known.
    """

    def __init__(self, message: str, line: int | None = None) -> None:
        self.message = message
        self.line = line
        super().__init__(message if line is None else f"line {line}: {message}")

    def __reduce__(self) -> tuple[type, tuple[str, int | None]]:
        return type(self), (self.message, self.line)

    @property
    def element(self) -> str:
        """`line n` or `file`: where a REST problem says it is."""
        return f"line {self.line}" if self.line is not None else "file"
