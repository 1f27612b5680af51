"""Fault detection and isolation from the loop's own signals (plain Python, no ROS).

Each coil is a second gap sensor. Its flux linkage psi = L(delta) I = 2 C_f I / delta (Eq. 5's
inductance) obeys d psi/dt = V - R I whatever the gap does, so from the published coil currents
and the voltages the frames applied the monitor integrates psi of every magnet,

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
    three or four magnets of one frame show a residual alarm within the same window: what the
    frame's coils were given is not what its controller published (a controller whose voltages stop
    reaching its coils). The frame is named (``f{j}``), the estimate is the largest residual (m).

A part is named once, when first found; ``detected_t_s`` is the sim time of the sample that
decided it and ``onset_t_s`` the start of the window that showed it. Nothing is judged while a
magnet is near the stop (a measured or estimated gap below ``near_stop_m``), where the force and
flux law of the plant changes (the iron's saturation floor), nor before ``window_s`` of samples
are in. A fault present from the first sample is the vehicle's normal as far as the observer
knows: it cannot be told from the flux (its initial value comes from that same sample).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

#: default thresholds (SI), the one place for them: a healthy residual's window mean stays below
#: 30 um and its spread below 25 um (docs/faults.md), a bias of interest is 0.5 mm
DEFAULTS = {"window_s": 0.1, "bias_threshold_m": 1.5e-4, "noise_threshold_m": 5.0e-5,
            "stuck_motion_m": 1.0e-5, "open_current_a": 1.0e-6, "near_stop_m": 2.0e-3}
#: how many magnets of a frame alarmed at once make it the frame's controller
CONTROLLER_MAGNETS = 3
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


class FaultDetector:
    """The flux observer and the isolation rules of the module docstring, one step at a time.

    Parameters
    ----------
    params : VehicleParams (C_f, R, the magnet names)
    control_period_s : T
    delay_samples : the loop's computation delay d: the voltages stamped t_k apply from t_(k+d)
        (the plant's equilibrium voltages R I0 before)
    voltage_limit : the chopper's limit (V) the plant clips to, or None
    """

    def __init__(self, params, control_period_s: float, delay_samples: int = 0,
                 voltage_limit: float | None = None, **thresholds):
        unknown = set(thresholds) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"unknown threshold(s): {', '.join(sorted(unknown))}")
        self.th = {**DEFAULTS, **thresholds}
        self.p = params
        self.T = float(control_period_s)
        self.d = int(delay_samples)
        self.vlim = voltage_limit
        self.n = params.n_magnets
        self.names = params.magnet_names()
        self.w = max(2, int(round(self.th["window_s"] / self.T)))
        self._Cf2 = 2.0 * params.force_constant
        self.psi = None
        self._I = self._V = None
        self._queue = deque()
        self._buf = deque(maxlen=self.w)      # (t, measured gap, rate, estimated gap, I, V)
        self.findings = []
        self._named = set()
        self.open = np.zeros(self.n, dtype=bool)
        self.samples = 0
        self._streak = np.zeros(self.n, dtype=int)     # judgements in a row of one kind, per magnet
        self._alarms = np.zeros(self.n, dtype=int)     # judgements in a row with any alarm
        self._last_kind = [None] * self.n

    def restart(self):
        """Start the observer again from the next sample (a step it could not integrate over:
        missing from a log, or skipped): its flux, the delay queue, the window and the streaks.
        The parts named stay named. A fault already present at the restart is, from then on,
        the vehicle's normal to the observer (as at the first sample)."""
        self.psi = None
        self._I = self._V = None
        self._queue.clear()
        self._buf.clear()
        self._streak[:] = 0
        self._alarms[:] = 0
        self._last_kind = [None] * self.n

    # -- the observer ----------------------------------------------------------------
    def step(self, t_s: float, gaps, rates, currents, voltages, v_equilibrium=None) -> list:
        """Take step k: the measured gaps and rates stamped t_k (NaN: missing), the coil
        currents at t_k and the voltages the controllers published for step k. Returns the
        findings made now."""
        g = np.asarray(gaps, dtype=float)
        r = np.asarray(rates, dtype=float)
        I = np.asarray(currents, dtype=float)
        V = np.asarray(voltages, dtype=float)
        if self.vlim is not None:
            V = np.clip(V, -self.vlim, self.vlim)
        if self.d:
            self._queue.append(V)
            if len(self._queue) > self.d:
                V = self._queue.popleft()
            else:
                V = (np.asarray(v_equilibrium, dtype=float) if v_equilibrium is not None
                     else self.p.R * I)
        if self.psi is None:
            ok = np.isfinite(g) & (g > 0)
            self.psi = np.where(ok, self._Cf2 * I / np.where(ok, g, 1.0), np.nan)
        else:
            self.psi = self.psi + self.T * self._V - 0.5 * self.p.R * self.T * (self._I + I)
        self._I, self._V = I, V
        with np.errstate(divide="ignore", invalid="ignore"):
            est = self._Cf2 * I / self.psi
        self._buf.append((t_s, g, r, est, I, V))
        self.samples += 1
        return self._judge(t_s) if len(self._buf) == self.w else []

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
        ts = np.array([b[0] for b in self._buf])
        G = np.array([b[1] for b in self._buf])
        Rt = np.array([b[2] for b in self._buf])
        E = np.array([b[3] for b in self._buf])
        I = np.array([b[4] for b in self._buf])
        V = np.array([b[5] for b in self._buf])
        onset = float(ts[0])
        # dropout: a missing reading, now
        for n in np.flatnonzero(np.isnan(G[-1])):
            self._name(self.names[n], "sensor_dropout", None, t, float(t), out)
        # open coil: no current with a voltage applied, over the window
        opened = np.all(np.abs(I) < th["open_current_a"], axis=0) & np.any(np.abs(V) > OPEN_VOLTAGE_V, axis=0)
        for n in np.flatnonzero(opened & ~self.open):
            self.open[n] = True
            self._name(self.names[n], "magnet_out", None, t, onset, out)
        live = ~self.open & np.all(np.isfinite(G), axis=0) & np.all(np.isfinite(E), axis=0)
        if not live.any() or float(np.min(G[:, live])) < th["near_stop_m"]:
            self._streak[:] = 0
            self._alarms[:] = 0
            return out
        res = G - E
        kinds = [None] * self.n
        for n in np.flatnonzero(live):
            rn = res[:, n]
            mean, spread = float(rn.mean()), float(rn.std())
            big = rn[np.abs(rn) > 0.5 * th["noise_threshold_m"]]
            flips = float(np.mean(np.diff(np.sign(big)) != 0)) if len(big) > 2 else 0.0
            if np.ptp(G[:, n]) == 0.0 and np.all(Rt[:, n] == 0.0) and np.ptp(E[:, n]) > th["stuck_motion_m"]:
                kinds[n] = ("sensor_stuck", float(G[-1, n]))
            elif float(np.min(np.abs(rn))) > th["bias_threshold_m"] and spread < 0.5 * abs(mean):
                kinds[n] = ("sensor_bias", mean)
            elif spread > th["noise_threshold_m"] and abs(mean) < th["bias_threshold_m"] and flips > NOISE_FLIPS:
                kinds[n] = ("sensor_noise", spread)
            elif float(np.max(np.abs(rn))) > th["bias_threshold_m"]:
                kinds[n] = ("residual", float(np.max(np.abs(rn))))
        # a kind must hold for a whole window of judgements before it names the part
        for n in range(self.n):
            k = None if kinds[n] is None else kinds[n][0]
            self._streak[n] = self._streak[n] + 1 if (k is not None and k == self._last_kind[n]) else int(k is not None)
            self._alarms[n] = self._alarms[n] + 1 if k is not None else 0
            self._last_kind[n] = k
        held = [n for n in range(self.n) if kinds[n] is not None and self._streak[n] >= self.w]
        nm = self.p.n_magnets_per_frame
        for j in range(self.p.n_frames):
            # most of a frame's magnets in alarm together, whatever each one's kind: its coils are
            # not being given what its controller published
            frame = [n for n in range(j * nm, (j + 1) * nm) if self._alarms[n] >= self.w // 2]
            if len(frame) >= CONTROLLER_MAGNETS:
                worst = max(abs(kinds[n][1]) for n in frame)
                self._name(f"f{j + 1}", "controller", worst, t, onset, out)
                held = [n for n in held if not j * nm <= n < (j + 1) * nm]
        for n in held:
            kind, est = kinds[n]
            if kind != "residual":
                self._name(self.names[n], kind, est, t, float(ts[0]) - (self.w - 1) * self.T, out)
        return out

    def to_dicts(self) -> list:
        return [f.to_dict() for f in self.findings]


def faults_in_log(data, params) -> tuple:
    """``(findings as dicts, note)`` of a recorded run (a :class:`maglev_log.log_data.LogData`):
    the steps whose gaps, currents and every frame's voltages are all in the log, fed to
    :class:`FaultDetector` at the loop's declared rate and delay. ``note`` says why nothing was
    judged (no voltages recorded, the linear plant, a train's car) or ``"on"``."""
    if getattr(data, "car", 0):
        return [], "off: a train's car (the monitor watches the lone car)"
    loop = getattr(data, "loop", {}) or {}
    if loop.get("model", "nonlinear") != "nonlinear":
        return [], f"off: the {loop.get('model')} plant's currents do not obey the flux law"
    if not len(data.t_voltage) or not len(data.t_currents):
        return [], "off: the log has no voltages or no currents"
    ns = lambda t: np.round(np.asarray(t) * 1e9).astype(np.int64)  # noqa: E731
    tg, tc, tv = ns(data.t), ns(data.t_currents), ns(data.t_voltage)
    common, ig, ic = np.intersect1d(tg, tc, return_indices=True)
    common, k2, iv = np.intersect1d(common, tv, return_indices=True)
    ig, ic = ig[k2], ic[k2]
    V = data.voltages[iv]
    ok = np.all(np.isfinite(V), axis=1)
    if not ok.any():
        return [], "off: no step has every frame's voltages"
    rate = loop.get("control_rate_hz")
    T = 1.0 / rate if rate else float(np.median(np.diff(data.t)))
    fd = FaultDetector(params, T, int(loop.get("delay_samples", 0) or 0), params.voltage_limit)
    prev = None
    for n in np.flatnonzero(ok):
        if prev is not None and common[n] - common[prev] > 1.5 * T * 1e9:
            fd.restart()                      # a step missing from the log: start again
        fd.step(common[n] * 1e-9, data.gaps[ig[n]], data.gap_rates[ig[n]], data.currents[ic[n]], V[n])
        prev = n
    return fd.to_dicts(), "on"


def detect(params, t, gaps, rates, currents, voltages, control_period_s, delay_samples=0,
           voltage_limit=None, **thresholds) -> list:
    """Every finding over a record (arrays (n, 16) on the steps' times ``t``): what
    :class:`FaultDetector` names when it is given the record step by step."""
    fd = FaultDetector(params, control_period_s, delay_samples, voltage_limit, **thresholds)
    for k in range(len(t)):
        fd.step(float(t[k]), gaps[k], rates[k], currents[k], voltages[k])
    return fd.findings
