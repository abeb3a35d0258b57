"""A webhook sender whose start is cancelled (a takeover cut short by a shutdown) finishes
starting and is then stopped cleanly: no thread left running, none ending in an error."""

from __future__ import annotations

import asyncio
import logging
import time
from pathlib import Path

from backend.db.migrate import upgrade_head
from backend.db.session import make_engine, make_session_factory
from backend.fleet.store import Store
from backend.settings import Settings
from backend.webhooks.outbox import Outbox
from backend.webhooks.sender import WebhookSender


class SlowStartSender(WebhookSender):
    """Reads the outbox at start for 0.3 s (a busy database)."""

    def _read(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        time.sleep(0.3)
        return super()._read(*args, **kwargs)


def test_a_sender_whose_start_was_cancelled_is_stopped(tmp_path: Path, caplog) -> None:
    url = f"sqlite:///{tmp_path / 'fleet.db'}"
    upgrade_head(url)
    sessions = make_session_factory(make_engine(url))

    async def scenario() -> None:
        store = Store(url)
        sender = SlowStartSender(Settings(), sessions, store, Outbox(store), lambda _: None)
        starting = asyncio.create_task(sender.start())
        await asyncio.sleep(0.1)  # the thread is reading the outbox
        starting.cancel()
        await asyncio.gather(starting, return_exceptions=True)
        await asyncio.sleep(0.4)  # its read of the outbox is over
        thread = sender._thread
        assert thread is not None and thread.is_alive()  # started, waiting to be stopped
        await sender.stop()
        assert not thread.is_alive()

    with caplog.at_level(logging.ERROR, logger="backend.webhooks.sender"):
        asyncio.run(scenario())
    assert not caplog.records  # it was not cut off by an error
