"""The live view's core (maglev_monitor.live_view, no ROS) against Foxglove's own client
(tests/foxglove/live_client.mjs: @foxglove/ws-protocol 0.8.0 over ws 8.23.0, decoding with
@foxglove/rosmsg 5.0.5 and @foxglove/rosmsg2-serialization 3.1.0).

* A channel carries the CDR bytes it is given with the recorder's ``ros2msg`` schema: the client
  decodes every message to the values encoded, exactly.
* A viewer that stops reading (SIGSTOP) overflows its own queue: the SDK's overflow notice is
  counted for that viewer (foxglove-sdk 0.30.3 logs ``outbox for client ADDR full``), while a
  second viewer gets every message, in order.
* A port in use is a LiveViewError naming host and port.
"""
import json
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from foxglove_npm import node_with
from maglev_interfaces import contract
from maglev_interfaces.codecs import JointStateCodec
from maglev_monitor.live_view import LiveView, LiveViewError

FOXGLOVE = Path(__file__).resolve().parent / "foxglove"


def _client(url, topics, log: Path, until=None):
    node = node_with(["@foxglove/ws-protocol", "@foxglove/rosmsg", "@foxglove/rosmsg2-serialization", "ws"],
                     "the live view check")
    extra = ["--until", str(until)] if until else []
    return subprocess.Popen([node, str(FOXGLOVE / "live_client.mjs"), *extra, url, *topics],
                            stdout=open(log.with_suffix(".json"), "w"), stderr=open(log.with_suffix(".err"), "w"))


def _wait_viewers(view, n, topic, timeout_s=60.0):
    """Until ``n`` viewers have subscribed to ``topic`` (the SDK's listener says so)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if sum(topic in v for v in view.stats()["viewers"].values()) >= n:
            return
        time.sleep(0.02)
    raise AssertionError(f"{n} viewer(s) did not subscribe to {topic}: {view.stats()}")


def _result(p, log: Path) -> dict:
    p.wait(timeout=120)
    text = log.with_suffix(".json").read_text()
    assert text, log.with_suffix(".err").read_text()
    return json.loads(text)


def _gaps(n, seed=3):
    codec = JointStateCodec(contract.magnet_names(), frame_id="run1")
    rng = np.random.default_rng(seed)
    for k in range(n):
        g = 0.01 + 1e-4 * rng.standard_normal(16)
        yield k * 1_000_000, g, codec.encode(k * 1_000_000, position=g, velocity=np.zeros(16))


def test_a_foxglove_client_decodes_what_is_forwarded(tmp_path):
    view = LiveView(port=0)
    try:
        view.add_topic(contract.GAPS, contract.TYPES[contract.GAPS])
        view.add_topic(contract.CURRENTS, contract.TYPES[contract.CURRENTS])
        view.start()
        assert view.url.startswith("ws://127.0.0.1:") and view.port > 0
        p = _client(view.url, [contract.GAPS], tmp_path / "c", until=500)
        _wait_viewers(view, 1, contract.GAPS)
        sent = {}
        for ns, g, data in _gaps(500):
            sent[ns] = g
            view.forward(contract.GAPS, data)
        res = _result(p, tmp_path / "c")
        st = view.stats()
    finally:
        view.close()
    assert st["forwarded"] == {contract.GAPS: 500, contract.CURRENTS: 0} and st["viewers_seen"] == 1
    assert set(res["channels"]) == {contract.GAPS, contract.CURRENTS}
    ch = res["channels"][contract.GAPS]
    assert (ch["schemaName"], ch["encoding"], ch["schemaEncoding"]) == ("sensor_msgs/msg/JointState", "cdr", "ros2msg")
    got = res["topics"][contract.GAPS]
    assert got["error"] is None and got["decoded"] == got["count"] == 500
    assert [m["stamp_ns"] for m in got["samples"]] == sorted(sent)
    for m in got["samples"]:
        np.testing.assert_array_equal(m["position"], sent[m["stamp_ns"]])
        assert m["name"] == contract.magnet_names()


def test_a_stalled_viewer_overflows_alone(tmp_path):
    n = 50_000
    view = LiveView(port=0, viewer_backlog=1024)
    try:
        view.add_topic(contract.GAPS, contract.TYPES[contract.GAPS])
        view.start()
        stalled = _client(view.url, [contract.GAPS], tmp_path / "stalled")
        _wait_viewers(view, 1, contract.GAPS)
        os.kill(stalled.pid, signal.SIGSTOP)
        healthy = _client(view.url, [contract.GAPS], tmp_path / "healthy", until=n)
        _wait_viewers(view, 2, contract.GAPS)
        for k, (_, _, data) in enumerate(_gaps(n)):
            view.forward(contract.GAPS, data)
            if k % 100 == 99:
                time.sleep(0.01)         # 10 kHz: what a viewer that reads keeps up with
        res = _result(healthy, tmp_path / "healthy")
        st = view.stats()
    finally:
        os.kill(stalled.pid, signal.SIGCONT)
        stalled.kill()
        view.close()
    got = res["topics"][contract.GAPS]
    assert got["count"] == n and [m["stamp_ns"] for m in got["samples"]] == [k * 1_000_000 for k in range(n)]
    assert len(st["viewer_overflows"]) == 1 and sum(st["viewer_overflows"].values()) >= 1, st


def test_a_port_in_use_is_named():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(LiveViewError, match=f"127.0.0.1:{port}"):
            LiveView(port=port).start()
