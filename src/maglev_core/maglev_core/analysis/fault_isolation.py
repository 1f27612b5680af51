"""Fault detection and isolation from the loop's own signals (plain Python, no ROS).

Each coil is a second gap sensor. Its flux linkage psi = L(delta) I = 2 C_f I / delta (Eq. 5's
inductance) obeys d psi/dt = V - R I whatever the gap does, so from the coil currents and the
voltages the coils were given (both on ``/maglev/currents``: its ``effort`` and ``position``) the
monitor integrates psi of every magnet,

    psi_(k+1) = psi_k + T V_k - R T (I_k + I_(k+1)) / 2,

starting from the first sample (psi_0 = 2 C_f I_0 / delta_0 of the measured gap), and reads the
gap the coil sees, delta_hat = 2 C_f I / psi. The residual r_n = delta_n(measured) - delta_hat_n
is zero for a healthy magnet (to the integration's error: microns over a minute, a guideway ride
included) and says, magnet by magnet, what is wrong:

``sensor_bias``
    the residual holds a steady offset: |mean r| over the window above ``bias_threshold_m`` and its
    spread below half of it; the estimate is the mean (m).
``sensor_noise``
    the residual's spread (standard deviation over the window) above ``noise_threshold_m`` with a
    mean below it; the estimate is the spread (m RMS).
``sensor_stuck``
    the measured gap has not changed over the window (and its rate is 0) while the coil's gap has
    moved by more than ``stuck_motion_m``.
``sensor_dropout``
    the gap is missing (NaN) in the message.
``magnet_out``
    the coil carries no current (|I| below ``open_current_a``) over the window while its voltage
    is not 0 (at least :data:`OPEN_VOLTAGE_V` once): an open coil (a live coil's current is never
    that small: it carries its share of the weight). Its flux is then meaningless and it is left out of the rest.
``controller``
    three or four coils of one frame were not given what its controller answered (the currents'
    ``position`` against their ``velocity``), over the window, where the chopper's limit does not
    explain it: the frame's answers stop reaching its coils. The frame is named (``f{j}``), the
    estimate is the largest difference (V).

A part is named once, when first found; ``detected_t_s`` is the sim time of the sample that
decided it and ``onset_t_s`` the start of the window that showed it. Nothing is judged while a
magnet is near the stop (a measured or estimated gap below ``near_stop_m``), where the force and
flux law of the plant changes (the iron's saturation floor), nor before ``window_s`` of samples
are in. A fault present from the first sample is the vehicle's normal as far as the observer
knows: it cannot be told from the flux (its initial value comes from that same sample).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: default thresholds (SI), the one place for them: a healthy residual's window mean stays below
#: 30 um and its spread below 25 um (docs/faults.md), a bias of interest is 0.5 mm
DEFAULTS = {"window_s": 0.1, "bias_threshold_m": 1.5e-4, "noise_threshold_m": 5.0e-5,
            "stuck_motion_m": 1.0e-5, "open_current_a": 1.0e-6, "near_stop_m": 2.0e-3}
#: how many magnets of a frame alarmed at once make it the frame's controller
CONTROLLER_MAGNETS = 3
#: a coil given this much less or more than its controller answered (V) was not given the answer
ACTUATOR_TOL_V = 1e-6
#: the rules are judged every this much of samples (s; a missing reading at once)
JUDGE_EVERY_S = 0.01
#: an open coil: no current while a voltage of at least this (V) is applied in the window
OPEN_VOLTAGE_V = 1e-3
#: noise changes the residual's sign: at least this fraction of its large samples in a row
NOISE_FLIPS = 0.25


@dataclass(frozen=True)
class FaultFinding:
    """A faulty part named by the monitor.

    part : ``f{j}m{k}`` (a magnet's sensor or coil) or ``f{j}`` (a frame's controller)
    kind : sensor_bias, sensor_noise, sensor_stuck, sensor_dropout, magnet_out, controller
    estimate : the bias (m), the noise RMS (m), the stuck value (m), the largest residual (m), or
        None (dropout, open coil)
    detected_t_s : sim time the finding was made
    onset_t_s : start of the window that showed it
    """

    part: str
    kind: str
    estimate: float | None
    detected_t_s: float
    onset_t_s: float

    def to_dict(self) -> dict:
        return {"part": self.part, "kind": self.kind, "estimate": self.estimate,
                "detected_t_s": self.detected_t_s, "onset_t_s": self.onset_t_s}


_KINDS = (None, "sensor_stuck", "sensor_bias", "sensor_noise", "residual")


class FaultDetector:
    """The flux observer and the isolation rules of the module docstring, one step at a time.

    The window is a ring of arrays; the rules are judged, for all magnets at once, every
    :data:`JUDGE_EVERY_S` of samples (a missing reading at once).

    Parameters
    ----------
    params : VehicleParams (C_f, R, the magnet names)
    control_period_s : T
    voltage_limit : the chopper's limit (V): a coil at it was given less than was asked, rightly
    """

    def __init__(self, params, control_period_s: float, voltage_limit: float | None = None, **thresholds):
        unknown = set(thresholds) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"unknown threshold(s): {', '.join(sorted(unknown))}")
        self.th = {**DEFAULTS, **thresholds}
        self.p = params
        self.T = float(control_period_s)
        self.vlim = voltage_limit
        self.n = params.n_magnets
        self.names = params.magnet_names()
        self.w = max(2, int(round(self.th["window_s"] / self.T)))
        self.every = max(1, int(round(JUDGE_EVERY_S / self.T)))
        #: judgements in a row a kind must hold: a whole window's worth
        self.hold = max(1, self.w // self.every)
        self._Cf2 = 2.0 * params.force_constant
        self.findings = []
        self._named = set()
        self.open = np.zeros(self.n, dtype=bool)
        self.samples = 0
        self.restart()

    def restart(self):
        """Start the observer again from the next sample (a step it could not integrate over:
        missing from a log, or skipped): its flux, the delay queue, the window and the streaks.
        The parts named stay named. A fault already present at the restart is, from then on,
        the vehicle's normal to the observer (as at the first sample)."""
        n, w = self.n, self.w
        self.psi = None
        self._I = None
        self._t = np.zeros(w)
        self._G, self._R, self._E = np.zeros((w, n)), np.zeros((w, n)), np.zeros((w, n))
        self._Iw, self._Vw, self._Aw = np.zeros((w, n)), np.zeros((w, n)), np.zeros((w, n))
        self._pos = 0
        self._filled = 0
        self._since = 0
        self._streak = np.zeros(n, dtype=int)     # judgements in a row of one kind, per magnet
        self._alarms = np.zeros(n, dtype=int)     # judgements in a row with any alarm
        self._last_kind = np.zeros(n, dtype=int)  # index into _KINDS

    # -- the observer ----------------------------------------------------------------
    def step(self, t_s: float, gaps, rates, currents, applied, command=None) -> list:
        """Take step k: the measured gaps and rates stamped t_k (NaN: missing), the coil
        currents at t_k, the voltages the coils were given over the step that ended at t_k and
        the controllers' answer that step carried out (None: not known). Returns the findings
        made now."""
        g = np.asarray(gaps, dtype=float)
        I = np.asarray(currents, dtype=float)
        V = np.asarray(applied, dtype=float)
        C = V if command is None else np.asarray(command, dtype=float)
        if self.psi is None:
            ok = np.isfinite(g) & (g > 0)
            self.psi = np.where(ok, self._Cf2 * I / np.where(ok, g, 1.0), np.nan)
        else:
            self.psi = self.psi + self.T * V - 0.5 * self.p.R * self.T * (self._I + I)
        self._I = I
        with np.errstate(divide="ignore", invalid="ignore"):
            est = self._Cf2 * I / self.psi
        # what the coils got against what was asked (the chopper's limit explains a coil at it)
        gap_v = np.abs(V - C)
        if self.vlim is not None:
            gap_v = np.where(np.abs(V) >= self.vlim * (1.0 - 1e-12), 0.0, gap_v)
        i = self._pos
        self._t[i] = t_s
        self._G[i], self._R[i], self._E[i], self._Iw[i], self._Vw[i], self._Aw[i] = g, rates, est, I, V, gap_v
        self._pos = (i + 1) % self.w
        self._filled = min(self._filled + 1, self.w)
        self.samples += 1
        out = []
        if np.isnan(g).any():
            for n in np.flatnonzero(np.isnan(g)):
                self._name(self.names[n], "sensor_dropout", None, t_s, t_s, out)
        self._since += 1
        if self._filled == self.w and self._since >= self.every:
            self._since = 0
            out += self._judge(t_s)
        return out

    # -- isolation ----------------------------------------------------------------------
    def _name(self, part, kind, estimate, t, onset, out):
        if part in self._named:
            return
        self._named.add(part)
        f = FaultFinding(part, kind, None if estimate is None else float(estimate), float(t), float(onset))
        self.findings.append(f)
        out.append(f)

    def _judge(self, t) -> list:
        th = self.th
        out = []
        G, E, Rt, I, V = self._G, self._E, self._R, self._Iw, self._Vw
        onset = float(self._t[self._pos])                     # the oldest sample of the window
        # open coil: no current with a voltage applied, over the window
        opened = np.all(np.abs(I) < th["open_current_a"], axis=0) & np.any(np.abs(V) > OPEN_VOLTAGE_V, axis=0)
        for n in np.flatnonzero(opened & ~self.open):
            self.open[n] = True
            self._name(self.names[n], "magnet_out", None, t, onset, out)
        nm = self.p.n_magnets_per_frame
        not_given = np.all(self._Aw > ACTUATOR_TOL_V, axis=0)
        for j in range(self.p.n_frames):
            # most of a frame's coils not given its controller's answer, the whole window long
            frame = [n for n in range(j * nm, (j + 1) * nm) if not_given[n]]
            if len(frame) >= CONTROLLER_MAGNETS:
                self._name(f"f{j + 1}", "controller", float(np.max(self._Aw[:, frame])), t, onset, out)
        live = ~self.open & np.all(np.isfinite(G), axis=0) & np.all(np.isfinite(E), axis=0)
        if not live.any() or float(np.min(G[:, live])) < th["near_stop_m"]:
            self._streak[:] = 0
            self._alarms[:] = 0
            return out
        with np.errstate(invalid="ignore"):
            res = np.where(live, G - E, 0.0)
        mean, spread = res.mean(axis=0), res.std(axis=0)
        absr = np.abs(res)
        order = np.r_[self._pos:self.w, 0:self._pos]
        ro = res[order]
        big = np.abs(ro) > 0.5 * th["noise_threshold_m"]
        pairs = big[1:] & big[:-1]
        flips = ((np.sign(ro[1:]) != np.sign(ro[:-1])) & pairs).sum(axis=0) / np.maximum(pairs.sum(axis=0), 1)
        stuck = (np.ptp(G, axis=0) == 0.0) & np.all(Rt == 0.0, axis=0) & (np.ptp(E, axis=0) > th["stuck_motion_m"])
        bias = (absr.min(axis=0) > th["bias_threshold_m"]) & (spread < 0.5 * np.abs(mean))
        noise = (spread > th["noise_threshold_m"]) & (np.abs(mean) < th["bias_threshold_m"]) & (flips > NOISE_FLIPS)
        resid = absr.max(axis=0) > th["bias_threshold_m"]
        kind = np.where(stuck, 1, np.where(bias, 2, np.where(noise, 3, np.where(resid, 4, 0))))
        kind = np.where(live, kind, 0)
        est = np.select([kind == 1, kind == 2, kind == 3, kind == 4],
                        [G[self._pos - 1], mean, spread, absr.max(axis=0)], 0.0)
        # a kind must hold for a whole window of judgements before it names the part
        self._streak = np.where((kind != 0) & (kind == self._last_kind), self._streak + 1, (kind != 0).astype(int))
        self._alarms = np.where(kind != 0, self._alarms + 1, 0)
        self._last_kind = kind
        held = set(np.flatnonzero((kind != 0) & (self._streak >= self.hold)).tolist())
        for n in sorted(held):
            k = _KINDS[kind[n]]
            if k != "residual":
                # the oldest sample of the first window of the streak
                first = t - ((self._streak[n] - 1) * self.every + self.w - 1) * self.T
                self._name(self.names[n], k, float(est[n]), t, first, out)
        return out

    def to_dicts(self) -> list:
        return [f.to_dict() for f in self.findings]


def faults_in_log(data, params) -> tuple:
    """``(findings as dicts, note)`` of a recorded run (a :class:`maglev_log.log_data.LogData`):
    the steps whose gaps and currents (with the coils' voltages) are both in the log, fed to
    :class:`FaultDetector` at the loop's declared rate. ``note`` says why nothing was judged (a
    log without the coils' voltages, the linear plant, a train's car) or ``"on"``."""
    if getattr(data, "car", 0):
        return [], "off: a train's car (the monitor watches the lone car)"
    loop = getattr(data, "loop", {}) or {}
    if loop.get("model", "nonlinear") != "nonlinear":
        return [], f"off: the {loop.get('model')} plant's currents do not obey the flux law"
    applied = getattr(data, "coil_voltages", None)
    if applied is None or not len(data.t_currents) or not np.isfinite(applied).all(axis=1).any():
        return [], "off: the log's currents carry no coil voltages"
    ns = lambda t: np.round(np.asarray(t) * 1e9).astype(np.int64)  # noqa: E731
    common, ig, ic = np.intersect1d(ns(data.t), ns(data.t_currents), return_indices=True)
    rate = loop.get("control_rate_hz")
    T = 1.0 / rate if rate else float(np.median(np.diff(data.t)))
    fd = FaultDetector(params, T, params.voltage_limit)
    prev = None
    for n in range(len(common)):
        V, C = applied[ic[n]], data.coil_commands[ic[n]]
        if not np.isfinite(V).all():
            continue
        if prev is not None and common[n] - common[prev] > 1.5 * T * 1e9:
            fd.restart()                      # a step missing from the log: start again
        fd.step(common[n] * 1e-9, data.gaps[ig[n]], data.gap_rates[ig[n]], data.currents[ic[n]], V, C)
        prev = n
    return fd.to_dicts(), "on"


def detect(params, t, gaps, rates, currents, applied, control_period_s, commands=None,
           voltage_limit=None, **thresholds) -> list:
    """Every finding over a record (arrays (n, 16) on the steps' times ``t``): what
    :class:`FaultDetector` names when it is given the record step by step."""
    fd = FaultDetector(params, control_period_s, voltage_limit, **thresholds)
    for k in range(len(t)):
        fd.step(float(t[k]), gaps[k], rates[k], currents[k], applied[k],
                None if commands is None else commands[k])
    return fd.findings
