"""Test helpers on the real MQTT broker (Mosquitto at 127.0.0.1:1883): a recorder of every
message under a prefix, and a publisher for the messages a test injects."""

from __future__ import annotations

import threading
import time
import uuid
from dataclasses import dataclass

import paho.mqtt.client as mqtt

BROKER = ("127.0.0.1", 1883)
BROKER_URL = f"mqtt://{BROKER[0]}:{BROKER[1]}"


def unique_interface() -> str:
    """A VDA 5050 interface name of one test: its topics never cross another test's."""
    return f"lf{uuid.uuid4().hex[:12]}"


@dataclass(frozen=True, slots=True)
class Recorded:
    topic: str
    payload: bytes
    at: float  # time.monotonic()


class Recorder:
    """Subscribes to `pattern` (e.g. `uagv/#`) and keeps every message, in order."""

    def __init__(self, pattern: str) -> None:
        self.pattern = pattern
        self.messages: list[Recorded] = []
        self._lock = threading.Lock()
        self._subscribed = threading.Event()
        self._client = mqtt.Client(
            mqtt.CallbackAPIVersion.VERSION2, client_id=f"rec-{uuid.uuid4().hex[:8]}"
        )
        self._client.on_connect = self._on_connect
        self._client.on_subscribe = lambda *args: self._subscribed.set()
        self._client.on_message = self._on_message

    def _on_connect(self, client: mqtt.Client, *_args: object) -> None:
        client.subscribe(self.pattern, qos=1)

    def _on_message(
        self, _client: mqtt.Client, _userdata: object, message: mqtt.MQTTMessage
    ) -> None:
        with self._lock:
            self.messages.append(Recorded(message.topic, bytes(message.payload), time.monotonic()))

    def __enter__(self) -> Recorder:
        self._client.connect(*BROKER)
        self._client.loop_start()
        if not self._subscribed.wait(10):
            raise TimeoutError(f"no subscription to {self.pattern} on {BROKER}")
        return self

    def __exit__(self, *exc: object) -> None:
        self._client.loop_stop()
        self._client.disconnect()

    def on(self, suffix: str) -> list[Recorded]:
        """The messages whose topic ends with `suffix` (e.g. `/V1/order`)."""
        with self._lock:
            return [m for m in self.messages if m.topic.endswith(suffix)]


def publish(topic: str, payload: bytes) -> None:
    """Publish one message and wait until the broker has it (QoS 1)."""
    client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"pub-{uuid.uuid4().hex[:8]}")
    client.connect(*BROKER)
    client.loop_start()
    try:
        client.publish(topic, payload, qos=1).wait_for_publish(10)
    finally:
        client.loop_stop()
        client.disconnect()
