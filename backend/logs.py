"""Server logging: secrets never reach a log line, and the access log is a choice.

Browsers open websockets with a single-use `?ticket=...` (they cannot set headers on a
websocket), and URLs are what access logs record; `RedactSecrets` replaces the value of any
`token`, `key`, `ticket` or `password` query parameter, and anything that looks like one of
LabFleet's credentials, with `***` in every record of the server's loggers.

Writing a line per request costs about a tenth of the server's time under load (a write
and a flush each); the access log is therefore off unless `LABFLEET_ACCESS_LOG=true`.
"""

from __future__ import annotations

import logging
import re

# ?token=..., &api_key=..., ticket=..., password=... in URLs, and bare credentials.
_QUERY_SECRET = re.compile(r"((?:^|[?&;\s])(?:token|key|api_key|ticket|password)=)[^&\s\"']+", re.I)
_CREDENTIAL = re.compile(
    r"\b(lf[a-z]?_)[A-Za-z0-9_\-]{8,}|\b[A-Za-z0-9_\-]{20,}\.[A-Za-z0-9_\-]{20,}\b"
)


def redact(text: str) -> str:
    """`text` with credentials replaced by `***`."""
    text = _QUERY_SECRET.sub(r"\1***", text)
    return _CREDENTIAL.sub(lambda m: (m.group(1) or "") + "***", text)


class RedactSecrets(logging.Filter):
    """A filter that redacts credentials from a record's message and arguments."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.args:
            record.args = tuple(
                redact(a) if isinstance(a, str) else a
                for a in (record.args if isinstance(record.args, tuple) else (record.args,))
            )
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        return True


def install_redaction() -> None:
    """Redact credentials in every handler of the server's loggers (call after uvicorn
    configured them)."""
    for name in ("", "uvicorn", "uvicorn.access", "uvicorn.error", "backend", "labfleet"):
        for handler in logging.getLogger(name).handlers:
            if not any(isinstance(f, RedactSecrets) for f in handler.filters):
                handler.addFilter(RedactSecrets())


class NoConnectionLines(logging.Filter):
    """Drops uvicorn's line per websocket connection (`connection open`, `... [accepted]`):
    with the access log off they are the access log of websockets."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not (
            record.levelno == logging.INFO
            and isinstance(record.msg, str)
            and (record.msg.startswith(("connection ", '%s - "WebSocket')))
        )


def quiet_connections() -> None:
    """Leave websocket connection lines out of the server log (see `NoConnectionLines`)."""
    logging.getLogger("uvicorn.error").addFilter(NoConnectionLines())
