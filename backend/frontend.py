"""Serve the built web app (`frontend_dir`: index.html + assets) with an SPA fallback."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, HTTPException
from fastapi.responses import FileResponse

RESERVED_PREFIXES = ("api/", "live/", "docs", "openapi.json", "redoc")


def mount_frontend(app: FastAPI, frontend_dir: Path) -> bool:
    """Add `/` and a catch-all route that serve files or index.html; False if not built."""
    root = frontend_dir.resolve()
    index = root / "index.html"
    if not index.is_file():
        return False

    @app.get("/{path:path}", include_in_schema=False)
    def spa(path: str) -> FileResponse:
        if path.startswith(RESERVED_PREFIXES):
            raise HTTPException(404, "not found")
        candidate = (root / path).resolve()
        if path and candidate.is_file() and candidate.is_relative_to(root):
            return FileResponse(candidate)
        if "." in path.rsplit("/", 1)[-1]:
            raise HTTPException(404, "not found")  # a missing asset, not a client route
        return FileResponse(index, headers={"Cache-Control": "no-cache"})

    return True
