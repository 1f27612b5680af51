"""Faults of a run, applied by the plant at stated sim times (plain Python, no ROS).

A scenario's ``faults:`` is a list of ``{t_s, type, target, ...}`` (docs/faults.md):

``magnet_out`` (target ``f{j}m{k}``; ``reported``: true)
    the coil opens at t_s: no current, no force (:meth:`NonlinearPlant.open_coil`). Reported (the
    default) the coil's supply tells its frame's controller, whose feedforward shares the frame's
    load from the step stamped t_s on (:mod:`maglev_core.model.degraded`); unreported the laws
    keep the healthy feedforward.
``sensor_bias`` (target ``f{j}m{k}``, ``bias_m``)
    the published gap of that magnet reads ``bias_m`` more (its rate is unchanged).
``sensor_stuck`` (target ``f{j}m{k}``)
    the published gap holds the value it read at t_s, its rate 0.
``sensor_noise`` (target ``f{j}m{k}``, ``rms_m``, ``seed``: 0)
    white Gaussian noise of that RMS on the published gap, one draw per step from a generator
    seeded with ``seed`` and the magnet (two runs of the scenario read the same noise).
``sensor_dropout`` (target ``f{j}m{k}``)
    the gap is missing from the message: that magnet's position and velocity are NaN (the
    contract's "no reading"; the names and order stay, docs/interfaces.md). A controller holds
    that magnet's last reading and counts the steps it held.
``controller_silent`` (target ``f{j}``)
    frame j's voltages stop at t_s: the plant takes none of them from the step stamped t_s on and
    applies the silent-frame policy (its chopper holds the last voltages it was given).

Every fault lasts to the end of the run. The plant's history keeps the true gaps; the published
(and recorded) gaps are the measured ones.
"""
from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass

import numpy as np

from maglev_core.errors import MaglevError

FAULT_TYPES = ("magnet_out", "sensor_bias", "sensor_stuck", "sensor_noise", "sensor_dropout",
               "controller_silent")
SENSOR_FAULTS = ("sensor_bias", "sensor_stuck", "sensor_noise", "sensor_dropout")
#: the keys each type takes besides t_s, type and target (with their defaults; None: required)
_OPTIONS = {"magnet_out": {"reported": True}, "sensor_bias": {"bias_m": None}, "sensor_stuck": {},
            "sensor_noise": {"rms_m": None, "seed": 0}, "sensor_dropout": {}, "controller_silent": {}}
_MAGNET = re.compile(r"^f([1-4])m([1-4])$")
_FRAME = re.compile(r"^f([1-4])$")


class FaultError(MaglevError, ValueError):
    """A malformed fault; the message names the entry (``faults[2].bias_m``) and the value."""


@dataclass(frozen=True)
class Fault:
    """One fault: what, where, from when (sim s). ``index``: 0-based magnet (f1m1 = 0) or frame."""

    t_s: float
    type: str
    target: str
    reported: bool = True
    bias_m: float = 0.0
    rms_m: float = 0.0
    seed: int = 0

    @property
    def index(self) -> int:
        m = _MAGNET.match(self.target)
        if m:
            return (int(m.group(1)) - 1) * 4 + int(m.group(2)) - 1
        return int(_FRAME.match(self.target).group(1)) - 1

    def to_dict(self) -> dict:
        d = {"t_s": self.t_s, "type": self.type, "target": self.target}
        for k in _OPTIONS[self.type]:
            d[k] = getattr(self, k)
        return d


def _number(v, where, low=None, positive=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise FaultError(f"{where}: expected a finite number, got {v!r}")
    if positive and not v > 0:
        raise FaultError(f"{where}: expected a positive number, got {v!r}")
    if low is not None and v < low:
        raise FaultError(f"{where}: expected a number >= {low:g}, got {v!r}")
    return float(v)


def fault_from_dict(d, where: str = "faults[0]", delta0: float = 0.01) -> Fault:
    """One fault from its mapping, every value checked (the error names ``where`` and the key)."""
    if not isinstance(d, dict):
        raise FaultError(f"{where}: expected a mapping {{t_s, type, target, ...}}, got {d!r}")
    kind = d.get("type")
    if kind not in FAULT_TYPES:
        raise FaultError(f"{where}.type: expected one of {', '.join(FAULT_TYPES)}, got {kind!r}")
    allowed = {"t_s", "type", "target", *_OPTIONS[kind]}
    for k in d:
        if k not in allowed:
            raise FaultError(f"{where}.{k}: unknown key for {kind}; allowed: {', '.join(sorted(allowed))}")
    if "t_s" not in d:
        raise FaultError(f"{where}.t_s: missing (the sim time the fault starts, s)")
    t = _number(d["t_s"], f"{where}.t_s", low=0.0)
    target = d.get("target")
    pattern, what = ((_FRAME, "a frame f{j}, j = 1..4") if kind == "controller_silent"
                     else (_MAGNET, "a magnet f{j}m{k}, j and k = 1..4"))
    if not isinstance(target, str) or not pattern.match(target):
        raise FaultError(f"{where}.target: expected {what}, got {target!r}")
    opts = {}
    for k, default in _OPTIONS[kind].items():
        if k not in d:
            if default is None:
                raise FaultError(f"{where}.{k}: missing (required for {kind})")
            opts[k] = default
            continue
        v = d[k]
        if k == "reported":
            if not isinstance(v, bool):
                raise FaultError(f"{where}.reported: expected true or false, got {v!r}")
        elif k == "seed":
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise FaultError(f"{where}.seed: expected a whole number >= 0, got {v!r}")
        elif k == "bias_m":
            v = _number(v, f"{where}.bias_m")
            if not abs(v) < delta0:
                raise FaultError(f"{where}.bias_m: expected |bias| below the {delta0 * 1e3:g} mm gap, got {v!r}")
        else:
            v = _number(v, f"{where}.{k}", positive=True)
        opts[k] = v
    return Fault(t, kind, target, **opts)


def faults_from_list(raw, where: str = "faults", delta0: float = 0.01) -> tuple:
    """The faults of a list of mappings, sorted by start time (stable). A target faulted twice
    the same way is an error (it names both entries)."""
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise FaultError(f"{where}: expected a list of faults, got {raw!r}")
    out = [fault_from_dict(d, f"{where}[{i}]", delta0) for i, d in enumerate(raw)]
    seen = {}
    for i, f in enumerate(out):
        key = ("sensor" if f.type in SENSOR_FAULTS else f.type, f.target)
        if key in seen:
            raise FaultError(f"{where}[{i}]: {f.target} already has a "
                             f"{'sensor fault' if key[0] == 'sensor' else f.type} ({where}[{seen[key]}])")
        seen[key] = i
    per_frame = {}
    for i, f in enumerate(out):
        if f.type == "magnet_out" and f.reported:
            per_frame.setdefault(f.index // 4, []).append(i)
    for j, idx in per_frame.items():
        if len(idx) > 2:
            raise FaultError(f"{where}[{idx[2]}]: a third reported magnet_out on frame {j + 1}: a frame's "
                             "remaining magnets share its load only while two of them are left "
                             "(docs/faults.md); make it reported: false")
    return tuple(sorted(out, key=lambda f: f.t_s))


def faults_to_json(faults) -> str:
    return json.dumps([f.to_dict() for f in faults])


def faults_from_json(text: str, where: str = "faults_json", delta0: float = 0.01) -> tuple:
    if not text:
        return ()
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FaultError(f"{where}: not JSON ({exc.msg} at character {exc.pos})") from None
    return faults_from_list(raw, where, delta0)


def reported_magnets_out(faults, t_s: float) -> tuple:
    """The magnets (0-based) whose coils are reported open at sim time ``t_s``."""
    return tuple(sorted(f.index for f in faults if f.type == "magnet_out" and f.reported and f.t_s <= t_s))


class FaultSchedule:
    """The faults of one run as the plant applies them, step by step.

    :meth:`begin_step` (once per step, at t_k) returns the faults that start then; the plant opens
    the coils of ``magnet_out``; :meth:`measure` turns the true gaps and rates into the published
    ones; :meth:`silent` says whether frame j's voltages have stopped.
    """

    def __init__(self, faults, n_magnets: int = 16):
        self.faults = tuple(faults)
        self._next = 0
        self.active = []
        self._stuck = {}
        self._rng = {f.index: np.random.default_rng([f.seed, f.index]) for f in self.faults
                     if f.type == "sensor_noise"}
        self.n = n_magnets
        self._silent = set()
        self.started = []          # (t_s, fault) as they started

    def begin_step(self, t_s: float, gaps=None) -> list:
        """The faults starting at or before ``t_s`` not yet started (``gaps``: the true gaps now,
        what a stuck sensor holds)."""
        new = []
        eps = 1e-12
        while self._next < len(self.faults) and self.faults[self._next].t_s <= t_s + eps:
            f = self.faults[self._next]
            self._next += 1
            self.active.append(f)
            new.append(f)
            self.started.append((t_s, f))
            if f.type == "sensor_stuck" and gaps is not None:
                self._stuck[f.index] = float(gaps[f.index])
            elif f.type == "controller_silent":
                self._silent.add(f.index + 1)
        return new

    def measure(self, gaps, rates):
        """The published (gaps, rates): copies with every active sensor fault applied."""
        if not any(f.type in SENSOR_FAULTS for f in self.active):
            return gaps, rates
        g, r = np.array(gaps, dtype=float), np.array(rates, dtype=float)
        for f in self.active:
            n = f.index
            if f.type == "sensor_bias":
                g[n] += f.bias_m
            elif f.type == "sensor_stuck":
                g[n] = self._stuck.get(n, g[n])
                r[n] = 0.0
            elif f.type == "sensor_noise":
                g[n] += f.rms_m * float(self._rng[n].standard_normal())
            elif f.type == "sensor_dropout":
                g[n] = r[n] = math.nan
        return g, r

    def silent(self, frame: int) -> bool:
        """Whether frame j's (1-based) voltages have stopped (``controller_silent``)."""
        return frame in self._silent

    def account(self) -> list:
        """The faults that started, for the run's summary: their fields and when they applied."""
        return [{**f.to_dict(), "applied_t_s": t} for t, f in self.started]


__all__ = ["FAULT_TYPES", "Fault", "FaultError", "FaultSchedule", "fault_from_dict", "faults_from_json",
           "faults_from_list", "faults_to_json", "reported_magnets_out"]
