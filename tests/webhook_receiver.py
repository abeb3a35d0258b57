"""A real HTTP receiver of webhooks for tests: a threaded server on 127.0.0.1.

It verifies each delivery with the `standardwebhooks` library (the Standard Webhooks
reference verifier), keeps what it received, and answers as `behaviour` says: an HTTP
status, a delay, or a huge body. Deduplicating by `webhook-id` is the receiver's job.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from standardwebhooks import Webhook


@dataclass
class Received:
    message_id: str
    payload: dict[str, Any]
    verified: bool


@dataclass
class Behaviour:
    status: int = 200
    delay_s: float = 0.0
    body_bytes: int = 0


@dataclass
class Receiver:
    secret: str | None = None
    behaviour: Behaviour = field(default_factory=Behaviour)
    received: list[Received] = field(default_factory=list)  # every attempt that got here
    lock: threading.Lock = field(default_factory=threading.Lock)
    server: ThreadingHTTPServer | None = None

    @property
    def url(self) -> str:
        assert self.server is not None
        return f"http://127.0.0.1:{self.server.server_address[1]}/hook"

    def start(self, port: int = 0) -> Receiver:
        receiver = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                body = self.rfile.read(int(self.headers.get("content-length", 0)))
                behaviour = receiver.behaviour
                verified = False
                try:
                    payload: dict[str, Any] = json.loads(body)
                except ValueError:  # cut off: the sender gave up mid-request
                    return
                if receiver.secret:
                    try:
                        Webhook(receiver.secret).verify(body, dict(self.headers.items()))
                        verified = True
                    except Exception:
                        verified = False
                with receiver.lock:
                    receiver.received.append(
                        Received(self.headers.get("webhook-id", ""), payload, verified)
                    )
                if behaviour.delay_s:
                    time.sleep(behaviour.delay_s)
                answer = b"x" * behaviour.body_bytes
                try:
                    self.send_response(behaviour.status)
                    self.send_header("content-length", str(len(answer)))
                    self.end_headers()
                    self.wfile.write(answer)
                except OSError:
                    pass  # the sender gave up on us

            def log_message(self, *args: Any) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", port), Handler)
        self.server.daemon_threads = True
        threading.Thread(target=self.server.serve_forever, daemon=True).start()
        return self

    def stop(self) -> None:
        if self.server is not None:
            self.server.shutdown()
            self.server.server_close()
            self.server = None

    def unique(self) -> list[Received]:
        """What arrived, each `webhook-id` once (first arrival), in arrival order."""
        seen: set[str] = set()
        out = []
        with self.lock:
            for item in self.received:
                if item.message_id not in seen:
                    seen.add(item.message_id)
                    out.append(item)
        return out

    def types(self) -> list[str]:
        return [item.payload["type"] for item in self.unique()]
