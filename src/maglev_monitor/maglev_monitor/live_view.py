"""The live view's core: the running system served to Foxglove over the Foxglove WebSocket
protocol, with Foxglove's own SDK (``foxglove-sdk``). No ROS import: the node
(:mod:`maglev_monitor.live_view_node`) hands it each topic's CDR bytes as they arrive.

Every topic is one channel, message encoding ``cdr``, its schema the topic type's complete
``ros2msg`` definition exactly as the recorder writes it into the MCAP
(:func:`maglev_log.mcap_log.message_definition`): the Foxglove app decodes the live channel as
it decodes the log, and one layout (``config/foxglove/maglev_layout.json``) opens both.

Never in the loop's way: :meth:`LiveView.forward` only hands the bytes to the SDK, which queues
them for each viewer apart (``viewer_backlog`` messages; when a viewer's queue is full the SDK
drops that viewer's oldest message, the other viewers get everything). The SDK does not count
what it drops for a viewer; it logs ``outbox for client ADDR full`` once per overflow, and each
such episode is counted here per viewer (:meth:`LiveView.stats`). Messages the node itself could
not take in time are counted by the node (its readers are BEST_EFFORT, never acknowledged).
"""
from __future__ import annotations

import logging
import re
import threading

from maglev_core.errors import MaglevError

#: the SDK's logger of a viewer's full outbox (foxglove-sdk 0.30.3, checked in
#: tests/test_live_view_ros.py): one record per overflow, naming the viewer's address
_SDK_OVERFLOW_LOGGER = "foxglove.websocket.connected_client.send_lossy"
_SDK_OVERFLOW = re.compile(r"outbox for client (\S+) full")
#: the WebSocket subprotocols Foxglove clients offer: the SDK's server takes ``foxglove.sdk.v1``;
#: ``@foxglove/ws-protocol`` 0.8.0's client offers ``foxglove.websocket.v1`` by default
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")


class LiveViewError(MaglevError, ValueError):
    """The live view cannot serve (a port in use, a type with no definition)."""


class _OverflowCounter(logging.Handler):
    """Counts the SDK's ``outbox for client ADDR full`` records per viewer address."""

    def __init__(self):
        super().__init__(level=logging.INFO)
        self.by_viewer = {}
        self._lock = threading.Lock()

    def emit(self, record):
        try:
            m = _SDK_OVERFLOW.search(record.getMessage())
        except Exception:  # noqa: BLE001 - a record we cannot read is not an overflow
            return
        if m:
            with self._lock:
                self.by_viewer[m.group(1)] = self.by_viewer.get(m.group(1), 0) + 1

    def snapshot(self) -> dict:
        with self._lock:
            return dict(self.by_viewer)


def _install_overflow_counter() -> _OverflowCounter:
    """The SDK's logs reach Python's ``logging`` (foxglove.set_log_level; only the first call
    of a process takes effect): our counter on the overflow logger, which is not propagated (the
    SDK's INFO records would otherwise print for every overflow)."""
    import foxglove
    log = logging.getLogger(_SDK_OVERFLOW_LOGGER)
    for h in log.handlers:
        if isinstance(h, _OverflowCounter):
            return h
    counter = _OverflowCounter()
    log.addHandler(counter)
    log.setLevel(logging.INFO)
    log.propagate = False
    # the SDK's own records above INFO only, on stderr through a handler of its logger
    root = logging.getLogger("foxglove")
    if not root.handlers:
        h = logging.StreamHandler()
        h.setLevel(logging.WARNING)
        h.setFormatter(logging.Formatter("foxglove-sdk: %(levelname)s %(message)s"))
        root.addHandler(h)
        root.propagate = False
    foxglove.set_log_level("INFO")
    return counter


class _Viewers:
    """The SDK's listener: who is connected and subscribed to what."""

    def __init__(self):
        self._lock = threading.Lock()
        self.subscriptions = {}       # viewer id -> set of topics
        self.connected_total = 0

    # foxglove.ServerListener protocol
    def on_subscribe(self, client, channel):
        with self._lock:
            if client.id not in self.subscriptions:
                self.connected_total += 1
            self.subscriptions.setdefault(client.id, set()).add(channel.topic)

    def on_unsubscribe(self, client, channel):
        with self._lock:
            self.subscriptions.get(client.id, set()).discard(channel.topic)

    def snapshot(self) -> dict:
        with self._lock:
            return {str(k): sorted(v) for k, v in self.subscriptions.items() if v}


class LiveView:
    """A Foxglove WebSocket server with one ``cdr`` channel per topic: :meth:`add_topic` each,
    then :meth:`start`.

    Parameters
    ----------
    host, port : str, int
        Where to listen (default: the node's, 127.0.0.1: a viewer on another machine needs an
        explicit host). ``port`` 0 picks a free one (:attr:`port`).
    viewer_backlog : int
        Messages queued per viewer before its oldest is dropped (the SDK's
        ``message_backlog_size``; default: the node's).
    name : str
        The server's name shown by the Foxglove app.
    """

    def __init__(self, host: str | None = None, port: int | None = None,
                 viewer_backlog: int | None = None, name: str = "maglev"):
        import foxglove
        from maglev_monitor.live_view_params import LIVE_VIEW
        host = LIVE_VIEW["host"].default if host is None else host
        port = LIVE_VIEW["port"].default if port is None else port
        viewer_backlog = LIVE_VIEW["viewer_backlog"].default if viewer_backlog is None else viewer_backlog
        self._fg = foxglove
        self.overflows = _install_overflow_counter()
        self.viewers = _Viewers()
        self.context = foxglove.Context()
        self._server_args = dict(name=name, host=host, port=int(port), server_listener=self.viewers,
                                 message_backlog_size=int(viewer_backlog), context=self.context)
        self.server = None
        self.host = host
        self.port = int(port)
        self.channels = {}            # topic -> (foxglove.Channel, type name)
        self.forwarded = {}           # topic -> messages handed to the SDK

    def start(self):
        """Listen: after the channels are added (a viewer that connects while they are being
        made can be advertised one it cannot subscribe to yet: the SDK refuses it as unknown)."""
        try:
            self.server = self._fg.start_server(**self._server_args)
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types
            raise LiveViewError(f"cannot serve Foxglove on {self.host}:{self.port}: {exc}") from None
        self.port = int(self.server.port)
        return self

    def add_topic(self, topic: str, type_name: str, definition: str | None = None):
        """Serve ``topic`` (``pkg/msg/Type``); ``definition`` its complete ``ros2msg`` text
        (default: the recorder's, from the installed ``.msg`` files)."""
        if topic in self.channels:
            return self.channels[topic][0]
        if definition is None:
            from maglev_log import mcap_log
            try:
                definition = mcap_log.message_definition(type_name)
            except (mcap_log.LogError, ValueError) as exc:
                raise LiveViewError(f"topic {topic}: {exc}") from None
        fg = self._fg
        schema = fg.Schema(name=type_name, encoding="ros2msg", data=definition.encode())
        ch = fg.Channel(topic, schema=schema, message_encoding="cdr", context=self.context)
        self.channels[topic] = (ch, type_name)
        self.forwarded[topic] = 0
        return ch

    def forward(self, topic: str, data, log_time_ns: int | None = None) -> None:
        """Hand one message's CDR bytes to every viewer subscribed to ``topic`` (queued per
        viewer; never blocks)."""
        ch = self.channels[topic][0]
        ch.log(bytes(data), log_time=log_time_ns)
        self.forwarded[topic] += 1

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def stats(self) -> dict:
        """``url``, ``topics``, ``forwarded`` (per topic), ``viewers`` (id -> subscribed
        topics), ``viewers_seen``, ``viewer_overflows`` (address -> overflow episodes)."""
        return {"url": self.url, "topics": len(self.channels), "forwarded": dict(self.forwarded),
                "viewers": self.viewers.snapshot(), "viewers_seen": self.viewers.connected_total,
                "viewer_overflows": self.overflows.snapshot()}

    def close(self):
        try:
            if self.server is not None:
                self.server.stop()
        finally:
            for ch, _ in self.channels.values():
                ch.close()
