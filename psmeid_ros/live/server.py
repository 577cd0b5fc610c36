"""The live view's Foxglove WebSocket server (foxglove-sdk; no rclpy).

:class:`LiveServer` listens on ``--foxglove HOST:PORT`` with its own foxglove
``Context`` (apart from the bag writer's), advertises the JSON channels of
:mod:`psmeid_ros.live.core` at once, and logs what the :class:`~psmeid_ros.live.core.
LiveFeed` makes of the messages handed to :meth:`LiveServer.offer`. ``offer`` is what the
publishing thread runs: the feed's look at a few header bytes and, for a message kept, a
put on a queue; a worker thread does the JSON and the sending, so the run's own threads
never wait on a client. A client that falls behind loses its oldest messages (the server's
per-client backlog, :data:`BACKLOG`), never the run's.
"""

from __future__ import annotations

import json
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from foxglove.websocket import ServerListener

from psmeid_ros.errors import ParameterError
from psmeid_ros.live.core import LIVE_CHANNELS, LiveAddress, LiveFeed, decimation_text, schemas

__all__ = ["BACKLOG", "LINGER_S", "LiveServer"]

#: Messages buffered per client before the oldest is dropped.
BACKLOG = 65536
#: After the last message, time the server stays up so that clients get what is queued, s.
LINGER_S = 0.5
#: Slice of the waits, s (a signal is seen between slices).
_POLL_S = 0.05


class _Listener(ServerListener):
    """The server's callbacks: counts subscriptions (foxglove's ``ServerListener``)."""

    def __init__(self) -> None:
        self.subscribed = threading.Event()
        self.subscriptions = 0

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.subscriptions += 1
        self.subscribed.set()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.subscriptions -= 1


class LiveServer:
    """The Foxglove WebSocket server of one run or replay.

    Args:
        address: where to listen.
        feed: the decimation and mapping.
        name: the server's name shown by clients.

    Raises:
        ParameterError: the address cannot be listened on (port in use, unknown host, an
            address not of this machine), named as ``--foxglove``.
    """

    def __init__(self, address: LiveAddress, feed: LiveFeed, name: str = "psmeid") -> None:
        import foxglove
        from foxglove import Channel, Context, Schema

        self.address = address
        self.feed = feed
        self.decimation = decimation_text(feed.stride, feed.rate_hz, feed.pace)
        self._context = Context()
        self._listener = _Listener()
        try:
            self._server = foxglove.start_server(
                name=name,
                host=address.host,
                port=address.port,
                context=self._context,
                server_listener=self._listener,
                message_backlog_size=BACKLOG,
            )
        except (RuntimeError, OverflowError, ValueError) as exc:
            why = str(exc).removeprefix("FoxgloveError: ").removeprefix("Failed to bind port: ")
            raise ParameterError(
                "--foxglove",
                address.given,
                f"a HOST:PORT this machine can listen on (PORT in 1-65535, free); {why}",
            ) from None
        self._channels: dict[str, Any] = {}
        for topic, (schema_name, schema) in schemas(self.decimation).items():
            self._channels[topic] = Channel(
                topic,
                schema=Schema(
                    name=schema_name,
                    encoding="jsonschema",
                    data=json.dumps(schema).encode(),
                ),
                message_encoding="json",
                context=self._context,
                metadata={"decimation": self.decimation},
            )
        assert tuple(self._channels) == LIVE_CHANNELS
        self._queue: queue.SimpleQueue[tuple[str, bytes] | None] = queue.SimpleQueue()
        self.sent: dict[str, int] = dict.fromkeys(LIVE_CHANNELS, 0)
        self._worker = threading.Thread(target=self._work, name="psmeid_live", daemon=True)
        self._worker.start()
        self._closed = False

    @property
    def url(self) -> str:
        """``ws://host:port`` of the server."""
        return self.address.url

    def offer(self, topic: str, data: bytes) -> None:
        """A message of the suite topic ``topic`` (its CDR bytes), in the publisher's or
        the reader's thread: kept or dropped by the feed, sent by the worker."""
        if self.feed.accept(topic, data):
            self._queue.put((topic, bytes(data)))

    def _work(self) -> None:
        channels, feed, sent = self._channels, self.feed, self.sent
        while True:
            item = self._queue.get()
            if item is None:
                return
            for msg in feed.convert(*item):
                channels[msg.topic].log(msg.body, log_time=msg.log_time_ns)
                sent[msg.topic] += 1

    def wait_for_client(self, timeout_s: float, stop: Callable[[], bool] = lambda: False) -> bool:
        """Wait until a client subscribed to a channel, at most ``timeout_s``; True if one
        did."""
        deadline = time.monotonic() + timeout_s
        while not self._listener.subscribed.wait(_POLL_S):
            if stop() or time.monotonic() >= deadline:
                return False
        return True

    def close(self, linger_s: float = LINGER_S) -> None:
        """Send what is queued, give clients ``linger_s`` to take it, stop (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._worker.join()
        if linger_s > 0 and self._listener.subscriptions > 0:
            time.sleep(linger_s)
        for channel in self._channels.values():
            channel.close()
        self._server.stop()
