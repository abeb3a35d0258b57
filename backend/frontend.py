"""Serve the built web app (`frontend_dir`: index.html + assets) with an SPA fallback.

The app is the router's default: it answers only what no route matches, so a path of the
API with another method still gets the API's 405 (with its `Allow`), not a page.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, HTTPException
from fastapi.responses import FileResponse
from starlette.types import Receive, Scope, Send

RESERVED_PREFIXES = ("api/", "live/", "docs", "openapi.json", "redoc")


def mount_frontend(app: FastAPI, frontend_dir: Path) -> bool:
    """Serve files or index.html for every GET no route takes; False if not built."""
    root = frontend_dir.resolve()
    index = root / "index.html"
    if not index.is_file():
        return False
    not_found = app.router.default

    async def spa(scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in ("GET", "HEAD"):
            await not_found(scope, receive, send)
            return
        path = scope["path"].lstrip("/")
        if path.startswith(RESERVED_PREFIXES):
            raise HTTPException(404, "not found")
        candidate = (root / path).resolve()
        if path and candidate.is_file() and candidate.is_relative_to(root):
            response = FileResponse(candidate)
        elif "." in path.rsplit("/", 1)[-1]:
            raise HTTPException(404, "not found")  # a missing asset, not a client route
        else:
            response = FileResponse(index, headers={"Cache-Control": "no-cache"})
        await response(scope, receive, send)

    app.router.default = spa
    return True
