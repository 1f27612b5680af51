"""``live_view``: the running system, live in Foxglove (``ros2 run maglev_monitor live_view``,
``maglev run --live PORT``, ``ros2 launch maglev_bringup maglev.launch.py live:=PORT``).

Serves every topic of the contract (of a train of ``n_cars``: every car's) to the Foxglove app
over the Foxglove WebSocket protocol, through Foxglove's own SDK
(:mod:`maglev_monitor.live_view`): open ``ws://127.0.0.1:8765`` in the app (*Open connection*,
*Foxglove WebSocket*), and ``config/foxglove/maglev_layout.json`` for the panels. The channels
carry the CDR bytes as published, with the recorder's ``ros2msg`` schemas: the app decodes them
as it decodes the log. The monitor's verdict is on ``/diagnostics`` and, as numbers, on
``/maglev/monitor/state``.

Never slows the loop: its readers are BEST_EFFORT (the 1 kHz streams; the latched and stamped
inputs as offered, so a late view still gets the declarations), it acknowledges nothing, and
it is in no plant's ``ack_from``. A viewer that cannot keep up loses its oldest messages, that
viewer only (the SDK's per-viewer queue, ``viewer_backlog``), and each overflow is counted; a
hole in a publisher's sequence (what the view itself missed) is counted per topic. Only this
run's messages are served (``run_id``, or the run the plant declares on ``/maglev/loop``):
another run's are ignored and counted. Everything is on ``/diagnostics`` (status
"maglev live view") and in ``stats_file``.

Parameters: :data:`maglev_monitor.live_view_params.LIVE_VIEW`.
"""
from __future__ import annotations

import math
import struct
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node

from maglev_core import jsonio
from maglev_interfaces import contract, identity
from maglev_interfaces.codecs import set_stamp
from maglev_interfaces.msg_types import message_class
from maglev_interfaces.qos import qos_for
from maglev_interfaces.ros_node import (Rejects, SimClock, declare_table, diagnostic_status, io_node,
                                        run_node, stop_requested)
from maglev_interfaces.wait import WaitLoop

from .live_view import LiveView, LiveViewError
from .live_view_params import LIVE_VIEW

STATUS_NAME = "maglev live view"


class _Served:
    __slots__ = ("topic", "type", "cls", "sub", "count", "last_seq", "missed", "framed", "sensor")

    def __init__(self, topic, type_name, cls, sensor):
        self.topic, self.type, self.cls, self.sensor = topic, type_name, cls, sensor
        self.sub = None
        self.count = 0
        self.last_seq = 0
        self.missed = 0
        self.framed = type_name in identity.FRAMED_TYPES


class LiveViewNode(Node):
    def __init__(self):
        super().__init__("maglev_live_view")
        self.sim_clock = SimClock(self)     # use_sim_time: the ROS clock follows the gaps stamps
        P = declare_table(self, LIVE_VIEW)
        try:
            # only this run's messages: the fixed one, else the one the plant declares
            self.runs = identity.RunFilter(identity.check_run_id(P["run_id"]))
        except ValueError as exc:
            raise LiveViewError(str(exc)) from None
        self.batch_period = P["batch_period_s"]
        self.diag_period = P["diagnostics_period_s"]
        self.stats_file = P["stats_file"]
        self.rejects = Rejects(self.get_logger())
        self.view = LiveView(P["host"], P["port"], P["viewer_backlog"])
        self.io = io_node(self)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              qos_for(contract.DIAGNOSTICS, "publisher"))
        self.served = {}
        self._by_ptr = {}
        self._loop_name = self.resolve_topic_name(contract.local(contract.LOOP))
        self._gaps_name = self.resolve_topic_name(contract.local(contract.car_topic(
            contract.GAPS, contract.cars_of(P["n_cars"])[0])))
        self.last_gaps_ns = None
        for topic, type_name in contract.all_topics(P["n_cars"]).items():
            name = self.resolve_topic_name(contract.local(topic))
            if name in self.served or topic == contract.PROGRESS:
                continue        # the acknowledgements are the loop's bookkeeping, not a signal
            sensor = contract.qos_class(topic) == "sensor"
            qos = qos_for(topic, "lockstep", depth=P["reader_depth"] if sensor else None)
            s = _Served(name, type_name, message_class(type_name), sensor)
            self.view.add_topic(name, type_name)
            s.sub = self.io.create_subscription(s.cls, name, lambda m: None, qos, raw=True)
            self.served[name] = s
            self._by_ptr[s.sub.handle.pointer] = s
        self.view.start()           # every channel is there before a viewer can connect
        self.loop = WaitLoop(self.io, [s.sub for s in self.served.values()])
        self._last_diag = -math.inf
        self.get_logger().info(f"serving {len(self.served)} topics to Foxglove at {self.view.url}")
        print(f"live_view: Foxglove WebSocket at {self.view.url}", flush=True)

    @property
    def run(self):
        return self.runs.run

    def _take(self, s: _Served) -> int:
        take = s.sub.handle.take_message
        n = 0
        while True:
            try:
                r = take(s.cls, True)
            except Exception as exc:  # noqa: BLE001 - a bad sample: counted, never fatal
                self.rejects.reject(s.topic, "take failed", str(exc))
                continue
            if r is None:
                return n
            data, info = r
            seq = info.get("publication_sequence_number") or 0
            if s.sensor and s.last_seq and seq > s.last_seq + 1 and s.sub.get_publisher_count() == 1:
                s.missed += seq - s.last_seq - 1
            if seq > s.last_seq:
                s.last_seq = seq
            if not self.runs.ours(s.type, data, is_loop=s.topic == self._loop_name, framed=s.framed):
                self.rejects.ignore(s.topic, "another run")
                continue
            self.view.forward(s.topic, data, info.get("received_timestamp") or time.time_ns())
            s.count += 1
            if s.topic == self._gaps_name and len(data) >= 12:
                sec, nsec = struct.unpack_from("<iI", data, 4)
                self.last_gaps_ns = sec * 1_000_000_000 + nsec
            n += 1

    # ---- what it says ----------------------------------------------------------
    def stats(self) -> dict:
        st = self.view.stats()
        st.update(run=self.run or "", served={s.topic: s.count for s in self.served.values()},
                  missed={s.topic: s.missed for s in self.served.values() if s.missed},
                  rejected=self.rejects.as_dict(), ignored=self.rejects.ignored_dict())
        del st["forwarded"]         # = served: every message taken is handed to the SDK
        return st

    def _diagnostics(self, force=False):
        now = time.monotonic()
        if not force and now - self._last_diag < self.diag_period:
            return
        self._last_diag = now
        st = self.stats()
        overflows = sum(st["viewer_overflows"].values())
        missed = sum(st["missed"].values())
        level = DiagnosticStatus.WARN if overflows or missed or self.rejects.total else DiagnosticStatus.OK
        message = (f"serving {st['topics']} topics at {st['url']} to {len(st['viewers'])} viewer(s)"
                   + (f"; {overflows} viewer overflow(s): a viewer could not keep up, its oldest "
                      "messages were dropped" if overflows else "")
                   + (f"; {missed} message(s) missed by the view" if missed else ""))
        vals = {"url": st["url"], "viewers": len(st["viewers"]), "viewers_seen": st["viewers_seen"],
                "messages_served": sum(st["served"].values()), "viewer_overflows": overflows,
                "viewer_overflows_by_viewer": jsonio.dumps(st["viewer_overflows"]),
                "missed": missed, **self.rejects.diagnostic_values()}
        arr = DiagnosticArray()
        arr.header.frame_id = self.run or ""
        arr.status = [diagnostic_status(STATUS_NAME, "maglev_live_view", level, message, vals)]
        if self.context.ok():
            self.pub_diag.publish(arr)
        self.write_stats(st)

    def write_stats(self, st=None):
        if self.stats_file:
            from pathlib import Path
            p = Path(self.stats_file)
            tmp = p.with_name(p.name + ".tmp")
            tmp.write_text(jsonio.dumps(st or self.stats(), indent=1))
            tmp.replace(p)

    def spin(self):
        while not stop_requested():
            ready = self.loop.wait(0.1)
            for ptr in ready:
                s = self._by_ptr.get(ptr)
                if s is not None:
                    self._take(s)
            self.sim_clock.advance(self.last_gaps_ns)
            self._diagnostics()
            if ready and self.batch_period > 0:
                time.sleep(self.batch_period)    # take in batches: one wake-up per period
        self.write_stats()

    def destroy_node(self):
        try:
            self.view.close()
        finally:
            self.loop.destroy()
            self.io.destroy_node()
            super().destroy_node()


def main(args=None):
    return run_node("live_view", LiveViewNode, LiveViewNode.spin, args, own_signals=True)


if __name__ == "__main__":
    sys.exit(main())
