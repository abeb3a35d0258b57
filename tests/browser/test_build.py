"""The production build makes no request off the server's origin: no external URL in it."""

from __future__ import annotations

import re
from pathlib import Path

FRONTEND_DIST = Path(__file__).resolve().parents[2] / "frontend" / "dist"
URL = re.compile(rb"https?://[^\s\"'`<>)\\]*", re.IGNORECASE)
# XML namespace names Preact uses to create SVG/MathML elements: identifiers, never fetched.
ALLOWED = re.compile(
    rb"^https?://www\.w3\.org/(2000/svg|1999/xlink|1998/Math/MathML|1999/xhtml|XML/1998/namespace)$"
)


def test_production_build_has_no_external_url() -> None:
    files = [p for p in FRONTEND_DIST.rglob("*") if p.is_file()]
    assert (FRONTEND_DIST / "index.html") in files, "frontend/dist is not built"
    found = [
        f"{p.relative_to(FRONTEND_DIST)}: {m.group().decode(errors='replace')}"
        for p in files
        for m in URL.finditer(p.read_bytes())
        if not ALLOWED.match(m.group())
    ]
    assert not found, "external URLs in the build:\n" + "\n".join(found)
