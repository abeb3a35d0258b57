"""The verification snippet of docs/lims.md accepts the server's signatures, and only them."""

from __future__ import annotations

import re
import time
from typing import Any

from backend.webhooks import signing
from tests.conftest import REPO


def snippet_verify() -> Any:
    text = (REPO / "docs" / "lims.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    code = next(block for block in blocks if "def verify(" in block)
    namespace: dict[str, Any] = {}
    exec(compile(code, "docs/lims.md", "exec"), namespace)
    return namespace["verify"]


def test_the_documented_snippet_verifies_server_signatures() -> None:
    verify = snippet_verify()
    secret = signing.new_secret()
    body = '{"type":"job.delivered","timestamp":"2026-12-22T04:10:07+00:00","data":{"id":42}}'
    headers = signing.headers(secret, "msg_abc", int(time.time()), body)
    assert verify(secret, headers, body.encode())
    assert not verify(secret, headers, body.replace("42", "43").encode())
    assert not verify(signing.new_secret(), headers, body.encode())
    old = signing.headers(secret, "msg_abc", int(time.time()) - 3600, body)
    assert not verify(secret, old, body.encode())
    several = {**headers, "webhook-signature": "v1,bm9wZQ== " + headers["webhook-signature"]}
    assert verify(secret, several, body.encode())
