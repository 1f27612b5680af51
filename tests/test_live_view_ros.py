"""The live view (issue 23, part 1): ``maglev run --live PORT`` serves the running system to
Foxglove over the Foxglove WebSocket protocol with foxglove-sdk, checked with Foxglove's own
client (tests/foxglove/live_client.mjs: @foxglove/ws-protocol 0.8.0's FoxgloveClient over ws
8.23.0, @foxglove/rosmsg 5.0.5's parser, @foxglove/rosmsg2-serialization 3.1.0's reader; pinned
in tests/foxglove/package-lock.json).

What is checked:
* every contract topic is a channel with the recorder's ``ros2msg`` schema (the same text
  the MCAP holds), message encoding ``cdr``;
* the gaps a viewer decodes equal the plant's history at the same stamp, exactly (the view
  passes the plant's bytes through);
* a viewer that stalls (SIGSTOP) loses messages, that viewer only: a second viewer gets every
  gaps message from its first to the last step, the overflow is counted in summary.json, and
  the loop keeps the pace it was given (a quarter of real time, 10 % tolerance) with the
  recording complete. (scripts/bench_live_view.py compares the real-time factor with and
  without a stalled viewer on an idle machine.)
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
import yaml

from foxglove_npm import node_with
from maglev_interfaces import contract
from maglev_sim.history import read_history

pytestmark = pytest.mark.ros

FOXGLOVE = Path(__file__).resolve().parent / "foxglove"
CLIENT = FOXGLOVE / "live_client.mjs"
PINNED = {"@foxglove/ws-protocol": "0.8.0", "@foxglove/rosmsg": "5.0.5",
          "@foxglove/rosmsg2-serialization": "3.1.0", "ws": "8.23.0"}


@pytest.fixture(scope="module")
def maglev_exe(install_dir):
    return str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")


def _node():
    return node_with(PINNED, "the live view check")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _scenario(tmp_path, duration_s, **extra) -> Path:
    sc = {"duration_s": duration_s, "control_rate_hz": 1000, "plant": {"model": "nonlinear"},
          "speed": {"profile": "constant", "kmh": 400}, "aero": {"cl": 0.6, "cth": 0.0},
          "controller": {"type": "pd", "kp": 1800, "kd": 200},
          "disturbance": {"frame": 1, "dz_m": 1.0e-4}, "record": True, **extra}
    f = tmp_path / "live.yaml"
    f.write_text(yaml.safe_dump(sc))
    return f


class _Viewer:
    """A live_client.mjs process; ``wait_subscribed`` reads its stderr until it says so."""

    def __init__(self, url, topics, log: Path, channels=None):
        self.out = log.with_suffix(".json")
        self.err = log.with_suffix(".err")
        self.p = subprocess.Popen([_node(), str(CLIENT), url, *topics], stdout=open(self.out, "w"),
                                  stderr=open(self.err, "w"))
        self.n_topics = channels or len(topics)

    def wait_subscribed(self, timeout_s=120.0):
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            lines = self.err.read_text().split()
            if any(w.isdigit() and int(w) >= self.n_topics for w in lines[1::2]):
                return
            assert self.p.poll() is None, self.err.read_text()
            time.sleep(0.05)
        raise AssertionError(f"viewer did not subscribe within {timeout_s} s: {self.err.read_text()}")

    def result(self, timeout_s=60.0) -> dict:
        self.p.wait(timeout=timeout_s)
        text = self.out.read_text()
        assert text, self.err.read_text()
        return json.loads(text)


def _run(maglev_exe, scenario, out, *args):
    return subprocess.Popen([maglev_exe, "run", str(scenario), "--out", str(out), "--json", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(p, timeout_s=300):
    stdout, stderr = p.communicate(timeout=timeout_s)
    assert p.returncode == 0, stderr + stdout
    return json.loads(stdout)


def _served_topics() -> dict:
    """The contract's topics of one car but the acknowledgements: topic -> type."""
    return {t: ty for t, ty in contract.all_topics().items() if t != contract.PROGRESS}


def _history_by_stamp(out: Path) -> dict:
    arrays, _ = read_history(out / "plant_history.npz")
    return {int(round(t * 1e9)): g for t, g in zip(arrays["t"], arrays["gaps"])}


def test_a_foxglove_client_decodes_the_live_gaps_equal_to_the_plants(maglev_exe, tmp_path):
    port = _free_port()
    out = tmp_path / "run"
    run = _run(maglev_exe, _scenario(tmp_path, 3.0), out, "--live", str(port))
    viewer = _Viewer(f"ws://127.0.0.1:{port}", ["/maglev/gaps", "/maglev/monitor/state", "/diagnostics"],
                     tmp_path / "viewer")
    s = _finish(run)
    res = viewer.result()
    assert res["versions"] == PINNED
    assert res["subprotocol"] == "foxglove.sdk.v1"     # offered beside foxglove.websocket.v1
    # every contract topic is a channel, with the MCAP's schema and cdr
    expected = _served_topics()
    assert {t: c["schemaName"] for t, c in res["channels"].items()} == expected
    assert {c["encoding"] for c in res["channels"].values()} == {"cdr"}
    assert {c["schemaEncoding"] for c in res["channels"].values()} == {"ros2msg"}
    for t, v in res["topics"].items():
        assert v["error"] is None and v["decoded"] == v["count"] > 0, (t, v)
    # the gaps decoded equal the plant's history at their stamps, bit for bit
    hist = _history_by_stamp(out)
    gaps = res["topics"]["/maglev/gaps"]["samples"]
    assert len(gaps) >= 0.5 * len(hist), (len(gaps), len(hist))
    assert gaps[0]["name"] == contract.magnet_names()
    for m in gaps:
        assert np.array_equal(np.asarray(m["position"]), hist[m["stamp_ns"]]), m["stamp_ns"]
    # the monitor's verdict as numbers, by the contract's names
    st = res["topics"]["/maglev/monitor/state"]["samples"]
    assert st and st[-1]["name"] == list(contract.MONITOR_STATE_NAMES)
    assert st[-1]["position"][0] == pytest.approx(400.0)
    # the shipped layout's plots of these topics read numbers off the live messages
    from test_foxglove_layout import evaluate, layout_paths, load_layout, parse_path
    last = {t: v["samples"][-1] for t, v in res["topics"].items() if v["samples"]}
    plotted = [(pid, p) for pid, _, p in layout_paths(load_layout()) if parse_path(p)[0] in last]
    assert {parse_path(p)[0] for _, p in plotted} == {contract.GAPS, contract.MONITOR_STATE}
    for pid, path in plotted:
        v = evaluate(path, last[parse_path(path)[0]])
        assert v is None or isinstance(v, (int, float)), (pid, path, v)
    # what the view served is in summary.json
    lv = s["live_view"]
    assert lv["url"] == f"ws://127.0.0.1:{port}" and lv["viewers_seen"] == 1
    assert lv["served"]["/maglev/gaps"] == s["steps"] + 1 == len(hist)
    assert not lv["viewer_overflows"] and not lv["missed"]


#: the stalled-viewer run is paced at a quarter of real time: headroom for the tests running
#: beside it, so a loop that kept its pace is one that never waited for the view
PACE = 0.25


def test_a_stalled_viewer_loses_its_own_messages_only(maglev_exe, tmp_path):
    """SIGSTOP one viewer: its queue overflows (counted), the other viewer gets every gaps
    message, the loop keeps its pace and the recording is complete."""
    port = _free_port()
    out = tmp_path / "run"
    sc = _scenario(tmp_path, 4.0, live={"viewer_backlog": 256})
    d = yaml.safe_load(sc.read_text())
    d["plant"]["real_time_factor"] = PACE
    sc.write_text(yaml.safe_dump(d))
    run = _run(maglev_exe, sc, out, "--live", str(port))
    url = f"ws://127.0.0.1:{port}"
    stalled = _Viewer(url, [], tmp_path / "stalled", channels=len(_served_topics()))
    stalled.wait_subscribed()
    os.kill(stalled.p.pid, signal.SIGSTOP)
    healthy = _Viewer(url, ["/maglev/gaps"], tmp_path / "healthy")
    try:
        s = _finish(run)
    finally:
        os.kill(stalled.p.pid, signal.SIGCONT)
        stalled.p.kill()
    res = healthy.result()
    hist = _history_by_stamp(out)
    stamps = [m["stamp_ns"] for m in res["topics"]["/maglev/gaps"]["samples"]]
    steps = sorted(hist)
    # the healthy viewer: every step from its first to the last, in order
    assert stamps == steps[steps.index(stamps[0]):], "the healthy viewer lost messages"
    assert len(stamps) >= 0.5 * len(steps)
    lv = s["live_view"]
    assert lv["viewers_seen"] == 2
    assert len(lv["viewer_overflows"]) == 1 and sum(lv["viewer_overflows"].values()) >= 1, lv
    assert not lv["missed"], lv["missed"]
    # the loop and the recording do not notice: every step, at the pace asked for
    assert s["recording_complete"] and s["steps"] == 4000
    assert s["real_time_factor"] >= 0.9 * PACE, s["real_time_factor"]
    assert s["recorded"]["/maglev/gaps"] == s["steps"] + 1
