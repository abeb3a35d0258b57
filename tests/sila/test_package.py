"""The SiLA 2 server's package: a client of the RRC, its generated code from its feature."""

from __future__ import annotations

import ast
from pathlib import Path

from sila2.framework import Feature

PACKAGE = Path(__file__).resolve().parents[2] / "labfleet_sila"


def _imported_modules(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
    return names


def test_the_sila_server_never_imports_the_labfleet_server() -> None:
    """It talks to the RRC over REST only; the fleet's state has one owner."""
    sources = sorted(PACKAGE.rglob("*.py"))
    assert sources
    for path in sources:
        owned = {m for m in _imported_modules(path) if m.split(".")[0] == "backend"}
        assert not owned, f"{path.relative_to(PACKAGE.parent)} imports {owned}"


def test_the_generated_code_is_of_the_feature_definition() -> None:
    """generated/ holds the code generator's copy of the feature: an edit of the source
    without regenerating (docs/architecture.md says how) leaves them apart."""
    source = Feature(str(PACKAGE / "feature" / "TransportService-v1_0.sila.xml"))
    generated = Feature(
        str(PACKAGE / "generated" / "transportservice" / "TransportService.sila.xml")
    )
    assert source._feature_definition == generated._feature_definition
