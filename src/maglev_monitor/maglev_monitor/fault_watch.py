"""The monitor's fault detection on ROS: the currents and the frames' voltages beside the gaps,
paired by stamp, fed step by step to :class:`maglev_core.analysis.fault_isolation.FaultDetector`.

Step k is taken once its gaps, its currents and every frame's voltages stamped t_k are in (in
stamp order). A step that cannot complete (a newer one did, and this one is more than
:data:`MAX_PENDING` steps behind) is skipped and counted, and the flux observer starts again
from the next complete step: it cannot integrate across a step whose voltages it does not know.
The lone car's nonlinear plant only (the linear plant's currents do not obey the flux law).
"""
from __future__ import annotations

import numpy as np
from sensor_msgs.msg import JointState

from maglev_interfaces import contract
from maglev_interfaces.codecs import JointStateCodec
from maglev_interfaces.qos import qos_for
from maglev_interfaces.wait import take_raw

from maglev_core.analysis.fault_isolation import FaultDetector

#: steps a step may wait for its currents and voltages before it is skipped
MAX_PENDING = 200


class FaultWatch:
    """Currents and voltages of the lone car, paired with the gaps the monitor takes."""

    def __init__(self, io, rejects):
        self.rejects = rejects
        names = contract.magnet_names()
        nm = contract.MAGNETS_PER_FRAME
        self.sub_cur = io.create_subscription(JointState, contract.local(contract.CURRENTS), lambda m: None,
                                              qos_for(contract.CURRENTS, "reader", depth=1000), raw=True)
        self.v_topics = [contract.voltage_topic(j) for j in range(1, contract.N_FRAMES + 1)]
        self.subs_v = [io.create_subscription(JointState, contract.local(t), lambda m: None,
                                              qos_for(t, "reader", depth=1000), raw=True) for t in self.v_topics]
        self._frame_names = [names[j * nm:(j + 1) * nm] for j in range(contract.N_FRAMES)]
        self.set_run("")
        self.detector = None
        self.enabled_why = "no loop declared yet"
        self._gaps, self._cur, self._v = {}, {}, {}
        self.skipped = 0
        self.steps = 0

    @property
    def subscriptions(self) -> list:
        return [self.sub_cur, *self.subs_v]

    def set_run(self, run):
        self.run = run
        names = contract.magnet_names()
        nm = contract.MAGNETS_PER_FRAME
        self.c_cur = JointStateCodec(names, fields=("effort",), frame_id=run)
        self.c_v = [JointStateCodec(names[j * nm:(j + 1) * nm], fields=("effort",), frame_id=run)
                    for j in range(contract.N_FRAMES)]
        self._index_v = [{n: i for i, n in enumerate(names[j * nm:(j + 1) * nm])}
                         for j in range(contract.N_FRAMES)]

    def configure(self, params, decl):
        """The plant's loop declaration: the detector of its vehicle, rate and delay, for its run
        (a new run: everything of the old one forgotten)."""
        if decl.run != self.run:
            self.set_run(decl.run)
            self.detector = None
            self._gaps.clear()
            self._cur.clear()
            self._v.clear()
            self.skipped = self.steps = 0
        if decl.model != "nonlinear":
            self.detector, self.enabled_why = None, f"off: the {decl.model} plant's currents do not obey the flux law"
            return
        key = (id(params), decl.control_rate_hz, decl.delay_samples)
        if self.detector is None or getattr(self, "_key", None) != key:
            self.detector = FaultDetector(params, 1.0 / decl.control_rate_hz, decl.delay_samples,
                                          params.voltage_limit)
            self._gaps.clear()
            self._cur.clear()
            self._v.clear()
            self._key = key
            self.enabled_why = "on"

    def drain(self, ready, ptr):
        if self.detector is None:
            # off (no loop declared yet, the linear plant): taken and let go, nothing kept
            for sub in self.subscriptions:
                if ptr(sub) in ready:
                    for _ in take_raw(sub, JointState):
                        pass
            return []
        if ptr(self.sub_cur) in ready:
            for raw in take_raw(self.sub_cur, JointState):
                if not self.c_cur.frame_ok(raw):
                    continue                     # another run's: the gaps reader counts those
                ns, vals, why = self.c_cur.decode(raw)
                if why:
                    self.rejects.reject(contract.CURRENTS, why.split(":")[0], why)
                    continue
                self._cur.setdefault(ns, vals["effort"].copy())
        for j, sub in enumerate(self.subs_v):
            if ptr(sub) not in ready:
                continue
            for raw in take_raw(sub, JointState):
                if not self.c_v[j].frame_ok(raw):
                    continue
                ns, vals, why = self.c_v[j].decode(raw, index=self._index_v[j])
                if why:
                    self.rejects.reject(self.v_topics[j], why.split(":")[0], why)
                    continue
                v = self._v.setdefault(ns, [None] * contract.N_FRAMES)
                if v[j] is None:
                    v[j] = vals["effort"].copy()
        return self._advance()

    def take_gaps(self, ns, pos, vel):
        if self.detector is not None:
            self._gaps.setdefault(ns, (np.array(pos, dtype=float), np.array(vel, dtype=float)))
        return self._advance()

    def _advance(self) -> list:
        """Feed every complete step, in stamp order; the findings made."""
        out = []
        if self.detector is None:
            self._gaps.clear()
            self._cur.clear()
            self._v.clear()
            return out
        while self._gaps:
            ns = min(self._gaps)
            v = self._v.get(ns)
            if ns in self._cur and v is not None and all(x is not None for x in v):
                pos, vel = self._gaps.pop(ns)
                out += self.detector.step(ns * 1e-9, pos, vel, self._cur.pop(ns), np.concatenate(v))
                del self._v[ns]
                self.steps += 1
                continue
            newest = max(self._gaps)
            if newest - ns > MAX_PENDING * self.detector.T * 1e9:
                self._gaps.pop(ns)
                self._cur.pop(ns, None)
                self._v.pop(ns, None)
                self.skipped += 1
                self.detector.restart()        # the observer starts again after a gap
                continue
            break
        # what no gaps will ever ask for (older than every pending step)
        low = min(self._gaps) if self._gaps else None
        for d in (self._cur, self._v):
            for k in [k for k in d if low is None or k < low]:
                if low is not None or len(d) > MAX_PENDING:
                    del d[k]
        return out

    @property
    def findings(self) -> list:
        return [] if self.detector is None else self.detector.findings

    def values(self) -> dict:
        return {"fault_detection": self.enabled_why, "fault_steps": self.steps,
                "fault_steps_skipped": self.skipped,
                "faults": [f.to_dict() for f in self.findings]}
