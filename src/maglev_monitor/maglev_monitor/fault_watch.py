"""The monitor's fault detection on ROS: the coil currents and the voltages the coils were given
(``/maglev/currents``: ``effort``, ``position`` and the controllers' answer in ``velocity``) beside
the gaps, paired by stamp, fed step by step to
:class:`maglev_core.analysis.fault_isolation.FaultDetector`.

Step k is taken once its gaps and its currents stamped t_k are in (in stamp order). A step that
cannot complete (a newer one did, and this one is more than :data:`MAX_PENDING` steps behind) is
skipped and counted, and the flux observer starts again from the next complete step: it cannot
integrate across a step it does not know. The lone car's nonlinear plant only (the linear plant's
currents do not obey the flux law). One stream more than the monitor reads for its eigenvalues:
the currents carry what the observer needs.
"""
from __future__ import annotations

import numpy as np
from sensor_msgs.msg import JointState

from maglev_core.analysis.fault_isolation import FaultDetector
from maglev_interfaces import contract
from maglev_interfaces.codecs import JointStateCodec
from maglev_interfaces.qos import qos_for
from maglev_interfaces.wait import take_raw

#: steps a step's gaps may wait for its currents before it is skipped
MAX_PENDING = 200


class FaultWatch:
    """The lone car's currents (with the coils' voltages), paired with the gaps the monitor takes."""

    def __init__(self, io, rejects):
        self.rejects = rejects
        self.sub_cur = io.create_subscription(JointState, contract.local(contract.CURRENTS), lambda m: None,
                                              qos_for(contract.CURRENTS, "reader", depth=1000), raw=True)
        self.detector = None
        self.enabled_why = "no loop declared yet"
        self._gaps, self._cur = {}, {}
        self.skipped = 0
        self.steps = 0
        self.set_run("")

    @property
    def subscriptions(self) -> list:
        return [self.sub_cur]

    def set_run(self, run):
        self.run = run
        self.c_cur = JointStateCodec(contract.magnet_names(), fields=("position", "velocity", "effort"),
                                     frame_id=run)

    def _forget(self):
        self._gaps.clear()
        self._cur.clear()

    def configure(self, params, decl):
        """The plant's loop declaration: the detector of its vehicle and rate, for its run (a new
        run: everything of the old one forgotten)."""
        if decl.run != self.run:
            self.set_run(decl.run)
            self.detector = None
            self._forget()
            self.skipped = self.steps = 0
        if decl.model != "nonlinear":
            self.detector, self.enabled_why = None, f"off: the {decl.model} plant's currents do not obey the flux law"
            return
        key = (id(params), decl.control_rate_hz)
        if self.detector is None or getattr(self, "_key", None) != key:
            self.detector = FaultDetector(params, 1.0 / decl.control_rate_hz, params.voltage_limit)
            self._key = key
            self.enabled_why = "on"
            self._forget()

    def drain(self, ready, ptr):
        if ptr(self.sub_cur) not in ready:
            return []
        for raw in take_raw(self.sub_cur, JointState):
            if self.detector is None or not self.c_cur.frame_ok(raw):
                continue                     # off, or another run's (the gaps reader counts those)
            ns, vals, why = self.c_cur.decode(raw)
            if why:
                self.rejects.reject(contract.CURRENTS, why.split(":")[0], why)
                continue
            if ns not in self._cur:
                self._cur[ns] = (vals["effort"].copy(), vals["position"].copy(), vals["velocity"].copy())
        return self._advance()

    def take_gaps(self, ns, pos, vel):
        if self.detector is not None and ns not in self._gaps:
            self._gaps[ns] = (np.array(pos, dtype=float), np.array(vel, dtype=float))
        return self._advance()

    def _advance(self) -> list:
        """Feed every complete step, in stamp order; the findings made."""
        out = []
        if self.detector is None:
            self._forget()
            return out
        while self._gaps:
            ns = min(self._gaps)
            if ns in self._cur:
                pos, vel = self._gaps.pop(ns)
                cur, applied, command = self._cur.pop(ns)
                out += self.detector.step(ns * 1e-9, pos, vel, cur, applied, command)
                self.steps += 1
                continue
            if max(self._gaps) - ns > MAX_PENDING * self.detector.T * 1e9:
                self._gaps.pop(ns)
                self.skipped += 1
                self.detector.restart()        # the observer starts again after a gap
                continue
            break
        # currents no gaps will ask for any more (older than every pending step)
        low = min(self._gaps) if self._gaps else None
        stale = [k for k in self._cur if (low is not None and k < low)]
        if low is None and len(self._cur) > MAX_PENDING:
            stale = sorted(self._cur)[:len(self._cur) - MAX_PENDING]
        for k in stale:
            del self._cur[k]
        return out

    @property
    def findings(self) -> list:
        return [] if self.detector is None else self.detector.findings

    def values(self) -> dict:
        return {"fault_detection": self.enabled_why, "fault_steps": self.steps,
                "fault_steps_skipped": self.skipped,
                "faults": [f.to_dict() for f in self.findings]}
