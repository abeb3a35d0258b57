"""The LabFleet server (RRC) as the SiLA 2 server uses it: its REST API, with an API key.

The SiLA server is a client like a LIMS (docs/lims.md): it submits jobs with an
`Idempotency-Key`, so that a retried submission never sends a second robot, and reads
jobs, stations and robots. Transient failures (the server restarting or busy, a failover)
are retried for `patience_s`; refusals (4xx) are not.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import httpx

# Answers that mean "not now" rather than "no": a busy server, a standby, a proxy whose
# server is restarting. Retried with the same Idempotency-Key.
TRANSIENT_STATUS = frozenset({502, 503, 504})
MAX_BACKOFF_S = 5.0


class RrcUnreachable(RuntimeError):
    """The RRC could not be reached, or answered only 'busy', for the whole patience."""


class RrcStopped(RuntimeError):
    """The SiLA server is stopping: the call was given up."""


class RrcRefused(RuntimeError):
    """The RRC refused the request (4xx); `problems` are its (field, message) pairs."""

    def __init__(self, status: int, detail: Any) -> None:
        self.status = status
        self.problems = _problems(detail)
        text = "; ".join(f"{name}: {msg}" if name else msg for name, msg in self.problems)
        super().__init__(f"the LabFleet server answered {status}: {text}")


def _problems(detail: Any) -> list[tuple[str, str]]:
    """FastAPI's `detail` as (field, message) pairs: a 422's list names each field by its
    `loc` (e.g. ("source", "unknown station 'x'")); other errors are one message."""
    if isinstance(detail, Mapping) and "detail" in detail:
        detail = detail["detail"]
    if isinstance(detail, list):
        pairs = []
        for item in detail:
            if isinstance(item, Mapping):
                loc = item.get("loc") or []
                name = str(loc[-1]) if loc else ""
                pairs.append((name, str(item.get("msg", item))))
            else:
                pairs.append(("", str(item)))
        return pairs
    return [("", str(detail))]


@dataclass
class RrcClient:
    """REST calls to the RRC; safe to share between threads (httpx's pool is)."""

    base_url: str
    api_key: str
    timeout_s: float = 10.0
    patience_s: float = 60.0
    stopping: threading.Event = field(default_factory=threading.Event)
    _http: httpx.Client = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._http = httpx.Client(
            base_url=self.base_url.rstrip("/") + "/api/v1",
            headers={"Authorization": f"Bearer {self.api_key}"},
            timeout=self.timeout_s,
        )

    def close(self) -> None:
        self._http.close()

    def submit(self, body: dict[str, Any], idempotency_key: str) -> dict[str, Any]:
        """POST /jobs: the job (new, or the one this key made before)."""
        return dict(
            self._call("POST", "/jobs", json=body, headers={"Idempotency-Key": idempotency_key})
        )

    def job(self, job_id: int) -> dict[str, Any]:
        return dict(self._call("GET", f"/jobs/{job_id}"))

    def cancel(self, job_id: int) -> dict[str, Any]:
        return dict(self._call("POST", f"/jobs/{job_id}/cancel"))

    def stations(self) -> list[dict[str, Any]]:
        return list(self._call("GET", "/stations"))

    def robots(self) -> list[dict[str, Any]]:
        return list(self._call("GET", "/robots"))

    def _call(
        self,
        method: str,
        path: str,
        json: Any = None,
        headers: dict[str, str] | None = None,
    ) -> Any:
        """One request, retried with backoff while the RRC is unreachable or busy, at most
        `patience_s`; a 4xx is `RrcRefused` at once."""
        deadline = time.monotonic() + self.patience_s
        backoff = 0.25
        while True:
            problem: str
            wait = backoff
            try:
                answer = self._http.request(method, path, json=json, headers=headers)
            except httpx.TransportError as exc:
                problem = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            else:
                if answer.status_code < 400:
                    return answer.json() if answer.content else None
                if answer.status_code not in TRANSIENT_STATUS:
                    raise RrcRefused(answer.status_code, _json_or_text(answer))
                problem = f"HTTP {answer.status_code}"
                retry_after = answer.headers.get("Retry-After", "")
                if retry_after.isdigit():
                    wait = max(wait, float(retry_after))
            left = deadline - time.monotonic()
            if left <= 0:
                raise RrcUnreachable(
                    f"the LabFleet server at {self.base_url} did not answer {method} {path} "
                    f"within {self.patience_s:g} s (last: {problem})"
                )
            if self.stopping.wait(min(wait, MAX_BACKOFF_S, left)):
                raise RrcStopped(f"{method} {path} given up: the SiLA server is stopping")
            backoff = min(backoff * 2, MAX_BACKOFF_S)


def _json_or_text(answer: httpx.Response) -> Any:
    try:
        return answer.json()
    except ValueError:
        return answer.text[:500]
