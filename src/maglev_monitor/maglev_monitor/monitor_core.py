"""Online stability monitor (plain Python, no ROS).

Knows the operating point (speed, aerodynamic load, the controllers' declared
gains and control period), recomputes the closed-loop eigenvalues of the
sampled-data loop when it changes (rate-limited), and tracks which failure
mode holds, when and at what speed it first occurred, and the margin to the
predicted critical speed. Independently it judges a sliding window of the
measured gaps (:func:`maglev_core.analysis.observe.judge`) and says when model and
measurement disagree.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from maglev_core import model
from maglev_core.model import AeroLoad, gains_to_dict, simplify_gains
from maglev_core.analysis.observe import MIN_AMPLITUDE_M, judge, trend_order
from maglev_core.model.params import VehicleParams
from maglev_core.modes import MAGNET_LOCK, STABLE
from maglev_core.analysis.eigen import eigen_analysis
from maglev_core.analysis.event import gap_verdict
from maglev_core.analysis.search import CriticalSpeedSolver
from maglev_monitor.monitor_params import MONITOR

OK, WARN, ERROR = "OK", "WARN", "ERROR"
#: diagnostic_msgs' numbers of the levels
_LEVEL_NUMBER = {OK: 0, WARN: 1, ERROR: 2}
#: the speed counts as steady over a window when it varies less than this (m/s)
SPEED_STEADY_MPS = 0.05 / 3.6


@dataclass
class FirstFailure:
    mode: str
    sim_time_s: float
    speed_kmh: float
    source: str          # "model" or "measurement"
    car: int | None = None   # a train's: the car of the failure (None: the lone car)


@dataclass
class MonitorState:
    """What the monitor says now (all SI, speeds in km/h)."""

    level: str = OK
    message: str = "waiting for data"
    failure_mode: str | None = None          # model-based, at the current operating point
    largest_real_part: float | None = None   # sampled loop, continuous-equivalent, 1/s
    critical_frequency_hz: float | None = None
    continuous_largest_real_part: float | None = None
    continuous_critical_speed_kmh: float | None = None
    predicted_critical_speed_kmh: float | None = None
    predicted_mode: str | None = None
    margin_kmh: float | None = None
    measured_verdict: str | None = None
    measured_growth_rate_per_s: float | None = None
    measured_frequency_hz: float | None = None
    #: the measured oscillation is a sustained cycle larger than observe.LIMIT_CYCLE_FRACTION of
    #: the gap (a dynamic instability by its amplitude), and its amplitude (m)
    measured_limit_cycle: bool = False
    measured_amplitude_m: float | None = None
    disagreement: str | None = None
    first_failure: FirstFailure | None = None
    #: the smallest measured gap so far (m), its magnet (name) and sim time (s), and the
    #: transient verdict of it against the vehicle's allowed minimum (analysis.event.gap_verdict)
    min_gap_m: float | None = None
    min_gap_magnet: str | None = None
    min_gap_time_s: float | None = None
    transient_verdict: str | None = None
    #: a train's: the car and frame of the failure now, of the predicted one (None: the lone car)
    failure_car: int | None = None
    failure_frame: int | None = None
    predicted_car: int | None = None
    predicted_frame: int | None = None
    #: what lies past the predicted critical speed for the loop that runs (the nonlinear table of
    #: analysis.beyond.past_boundary, computed apart once per loop): its status and the table
    past_status: str = "waiting for the loop"
    past_table: dict | None = None
    eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))


def _where(car, frame, sep=", ") -> str:
    """``", car 3 frame 4"`` of a train's failure ("" for the lone car)."""
    if car is None:
        return ""
    return f"{sep}car {car}" + (f" frame {frame}" if frame is not None else "")


class StabilityMonitor:
    """See module docstring.

    Parameters
    ----------
    params : VehicleParams
    control_rate_hz : the loop's control rate (None: continuous)
    update_rate_hz : at most this many eigen updates per second of sim time
    warn_margin_kmh : WARN when the margin to the predicted critical speed is below this
    window_s : length of the measured-gap window
    min_amplitude_m : a measured growing mode counts once the gap deviation exceeds this
    """

    def __init__(self, params: VehicleParams, control_rate_hz: float | None,
                 update_rate_hz: float = MONITOR.default("update_rate_hz"),
                 warn_margin_kmh: float = MONITOR.default("warn_margin_kmh"),
                 window_s: float = MONITOR.default("window_s"), judge_period_s: float = 0.5,
                 min_amplitude_m: float = MIN_AMPLITUDE_M,
                 past_boundary: bool = MONITOR.default("past_boundary")):
        self.params = params
        self.control_period = 1.0 / control_rate_hz if control_rate_hz else None
        self.control_rate_hz = control_rate_hz
        self.min_interval = 1.0 / update_rate_hz if update_rate_hz > 0 else 0.0
        self.warn_margin = float(warn_margin_kmh)
        self.window_s = float(window_s)
        self.judge_period = float(judge_period_s)
        self.min_amplitude = float(min_amplitude_m)
        self.solver = CriticalSpeedSolver(params)
        #: the coils reported open (0-based): the loop predicted is the degraded vehicle's
        #: (maglev_core.model.degraded, the reported rule)
        self.magnets_out = ()
        self.gains = None                  # Gains or LoopGains of the loop that runs
        self.delay_samples = 0
        self.load = AeroLoad(0.0, 0.0)
        self.speed_mps = 0.0
        self.state = MonitorState()
        self._dirty = True
        self._last_update_t = -math.inf
        self._last_judge_t = -math.inf
        self._buf_t = deque()
        self._buf_g = deque()
        self._buf_v = deque()              # the speed at each gap sample
        self.n_updates = 0
        #: the table past the boundary wanted for the loop that runs: (key, arguments) or None
        self.past_wanted = None
        self.past_enabled = bool(past_boundary)

    # ---- inputs -----------------------------------------------------------
    def set_gains(self, gains):
        """Uniform :class:`Gains` or per-frame :class:`LoopGains` (None: nothing declared)."""
        self.set_loop(gains, self.control_rate_hz, self.delay_samples)

    def set_loop(self, gains, control_rate_hz, delay_samples: int = 0):
        """The loop that runs: its gains (Gains or LoopGains, None when no controller declared
        them), control rate (Hz; None: continuous) and computation delay (samples). Any
        change is re-predicted at the next :meth:`update_model`, whatever the rate limit."""
        gains = None if gains is None else simplify_gains(gains)
        rate = float(control_rate_hz) if control_rate_hz else None
        d = int(delay_samples or 0)
        if rate is None:
            d = 0
        if (gains, rate, d) != (self.gains, self.control_rate_hz, self.delay_samples):
            self.gains = gains
            self.control_rate_hz = rate
            self.control_period = None if rate is None else 1.0 / rate
            self.delay_samples = d
            self._dirty = True
            self._last_update_t = -math.inf      # a change of the loop is shown at once

    def set_magnets_out(self, magnets_out):
        """The coils reported open (0-based indices): from now on the predictions are the degraded
        vehicle's, its frames' loads shared by their remaining magnets."""
        out = tuple(sorted(int(n) for n in magnets_out))
        if out != self.magnets_out:
            self.magnets_out = out
            self.solver = CriticalSpeedSolver(self.params, magnets_out=out)
            self._dirty = True
            self._last_update_t = -math.inf

    def set_load(self, load: AeroLoad):
        if load != self.load:
            self.load = load
            self._dirty = True

    def set_speed(self, speed_mps: float):
        """The speed sets the margin and (with the load) the load direction: recompute."""
        if float(speed_mps) != self.speed_mps:
            self.speed_mps = float(speed_mps)
            self._dirty = True

    def add_gaps(self, t: float, gaps):
        if self._buf_t and t <= self._buf_t[-1]:
            if t < self._buf_t[-1] - 1.0:     # the clock went back: a new run
                self._buf_t.clear()
                self._buf_g.clear()
                self._buf_v.clear()
            else:
                return                        # a re-published step
        g = np.array(gaps, dtype=float)
        self._buf_t.append(float(t))
        self._buf_g.append(g)
        i = int(np.argmin(g))
        s = self.state
        if s.min_gap_m is None or g[i] < s.min_gap_m:
            s.min_gap_m, s.min_gap_magnet, s.min_gap_time_s = float(g[i]), self.magnet_names[i], float(t)
            verdict = gap_verdict(s.min_gap_m, self.params.min_allowed_gap)
            if verdict != s.transient_verdict:
                s.transient_verdict = verdict
                if verdict != "clear":
                    self._summarize()
        self._buf_v.append(self.speed_mps)
        while self._buf_t and self._buf_t[0] < t - self.window_s:
            self._buf_t.popleft()
            self._buf_g.popleft()
            self._buf_v.popleft()

    # ---- the model ----------------------------------------------------------
    def _direction(self):
        """(C_L, C_theta)-equivalent of the current load at the current speed, or None."""
        q = model.dynamic_pressure(self.params, self.speed_mps)
        if q <= 0:
            return None
        p = self.params
        return self.load.lift / (q * p.A_v), self.load.moment / (q * p.A_v * p.L_ref)

    @property
    def pending(self) -> bool:
        """Whether an input changed since the last model update."""
        return self._dirty

    def update_now(self, t: float) -> bool:
        """Update the model at sim time t if an input changed, whatever the rate limit (for a
        loop whose sim time stands still: no gaps flowing, a paused log)."""
        if self._dirty:
            self._last_update_t = -math.inf
        return self.update_model(t)

    def _update_due(self, t: float) -> bool:
        """Whether to recompute at sim time t (an input changed and the rate limit allows); when
        so, the update is counted and the inputs marked as taken."""
        if t < self._last_update_t:
            self._last_update_t = -math.inf      # the time base changed (new run, or sim time started)
        if not self._dirty or t - self._last_update_t < self.min_interval:
            return False
        self._last_update_t = t
        self._dirty = False
        self.n_updates += 1
        return True

    def update_model(self, t: float) -> bool:
        """Recompute if the operating point changed and the rate limit allows; True if done."""
        if not self._update_due(t):
            return False
        s = self.state
        if self.magnets_out:
            from maglev_core.model.degraded import shared_equilibrium
            eq = shared_equilibrium(self.params, self.load, self.magnets_out).as_equilibrium()
        else:
            eq = model.equilibrium(self.params, self.load)
        v_kmh = self.speed_mps * 3.6
        if eq.locked:
            s.failure_mode = MAGNET_LOCK
            s.largest_real_part = s.critical_frequency_hz = None
            s.eigenvalues = np.zeros(0, complex)
            self._first(MAGNET_LOCK, t, v_kmh, "model")
        elif self.gains is not None:
            ea = eigen_analysis(self.params, eq, self.gains, self.control_period, self.delay_samples)
            s.eigenvalues = ea.eigenvalues
            c = ea.critical
            s.largest_real_part = c.growth_rate
            s.critical_frequency_hz = c.frequency_hz
            s.failure_mode = ea.failure_mode if ea.failure_mode != STABLE else None
            if s.failure_mode:
                self._first(s.failure_mode, t, v_kmh, "model")
            if self.control_period is not None:   # the continuous loop, reported beside
                s.continuous_largest_real_part = eigen_analysis(
                    self.params, eq, self.gains, None).largest_real_part
            else:
                s.continuous_largest_real_part = s.largest_real_part
        else:
            s.failure_mode = None
            s.eigenvalues = np.zeros(0, complex)
            s.largest_real_part = s.critical_frequency_hz = None
        d = self._direction()
        if self.gains is not None and d is not None:
            r = self.solver.critical_speed(d[0], d[1], self.gains, self.control_rate_hz,
                                           self.delay_samples)
            rc = self.solver.critical_speed(d[0], d[1], self.gains, None)
            s.continuous_critical_speed_kmh = rc.critical_speed_kmh
            s.predicted_critical_speed_kmh = r.critical_speed_kmh
            s.predicted_mode = r.mode
            s.margin_kmh = None if r.critical_speed_kmh is None else r.critical_speed_kmh - v_kmh
        else:
            s.predicted_critical_speed_kmh = s.predicted_mode = s.margin_kmh = None
            s.continuous_critical_speed_kmh = None
        self._want_past(d)
        self._summarize()
        return True

    # ---- past the boundary ------------------------------------------------------
    def _want_past(self, d):
        """Ask for the table past the boundary of the loop that runs at load direction ``d``, or
        say why there is none. The table is computed apart (the node runs it in a worker process:
        seconds of nonlinear runs are no part of the loop's path) and set by :meth:`set_past`."""
        s = self.state
        why = None
        if not self.past_enabled:
            why = "not computed: past_boundary is false"
        elif self.gains is None or d is None:
            why = ("waiting for the controllers to declare their gains" if self.gains is None
                   else "waiting for a speed")
        elif not isinstance(self.gains, model.Gains):
            why = "not computed: per-frame gains (the nonlinear table takes uniform gains)"
        elif self.control_rate_hz is None:
            why = "not computed: a continuous loop (the nonlinear table needs the control rate)"
        elif not s.predicted_critical_speed_kmh:
            why = "not computed: no critical speed"
        if why is not None:
            self.past_wanted = None
            s.past_status, s.past_table = why, None
            return
        cl, cth = round(float(d[0]), 3), round(float(d[1]), 3)     # a new table per 0.001 of C_L
        key = (self.params.source, cl, cth, self.gains, self.control_rate_hz, self.delay_samples)
        if self.past_wanted is not None and self.past_wanted[0] == key:
            return
        self.past_wanted = (key, (self.params, cl, cth, self.gains, self.control_rate_hz, self.delay_samples))
        s.past_status, s.past_table = "computing", None

    def set_past(self, key, table=None, error=None):
        """The table computed for ``key`` (ignored unless it is still the loop that runs)."""
        if self.past_wanted is None or self.past_wanted[0] != key:
            return False
        s = self.state
        if error is not None:
            s.past_status, s.past_table = f"failed: {error}", None
        else:
            s.past_status, s.past_table = "ready", table
        self._summarize()
        return True

    def _past_text(self) -> str:
        """The table in a sentence: "past it (PD, 0.1 mm heave): limit cycle of 9.6 mm at 1.05 v*,
        ... (subcritical)"."""
        t = self.state.past_table
        if not t or not t.get("points"):
            return ""
        bits = []
        for p in t["points"]:
            what = p["outcome"].replace("_", " ")
            if p["outcome"] == "limit_cycle" and p["amplitude_mm"] is not None:
                what += f" of {p['amplitude_mm']:.1f} mm"
            elif p["outcome"] in ("contact", "drifts"):
                at = p["contact_time_s"] or p["departure_time_s"]
                if at is not None:
                    what += f" ({'contact' if p['contact_time_s'] else 'hold lost'} after {at:.1f} s)"
            bits.append(f"{what} at {p['speed_ratio']:g} v*")
        return (f"past it ({t['disturbance_mm']:g} mm heave): " + ", ".join(bits)
                + (f" ({t['bifurcation']})" if t.get("bifurcation") else ""))

    def _first(self, mode, t, v_kmh, source, car=None):
        if self.state.first_failure is None:
            self.state.first_failure = FirstFailure(mode, float(t), float(v_kmh), source, car)

    @property
    def magnet_names(self) -> list:
        """The names of the gaps judged (``f{j}m{k}``; a train's ``car{i}/f{j}m{k}``)."""
        return self.params.magnet_names()

    def measured_car(self) -> int | None:
        """The car of a measured failure (None: the lone car)."""
        return None

    # ---- the measurement ----------------------------------------------------
    def judge_measurement(self, t: float, stop_gap: float = 0.0) -> bool:
        if t - self._last_judge_t < self.judge_period or len(self._buf_t) < 50:
            return False
        if self._buf_t[-1] - self._buf_t[0] < 0.95 * self.window_s:
            return False          # judge full windows only: a short one is mostly transient
        self._last_judge_t = t
        tt = np.fromiter(self._buf_t, float, len(self._buf_t))
        gg = np.array(self._buf_g)
        # on a speed profile the gaps follow the changing load: that drift is no failure
        speed_varies = self._buf_v and (max(self._buf_v) - min(self._buf_v)) > SPEED_STEADY_MPS
        v = judge(tt, gg, self.params.delta0, names=self.magnet_names,
                  stop_gap=stop_gap, skip_s=0.0, min_amplitude_m=self.min_amplitude,
                  trend=trend_order(bool(speed_varies)))
        s = self.state
        s.measured_verdict = v.verdict
        s.measured_growth_rate_per_s = v.growth_rate_per_s
        s.measured_frequency_hz = v.frequency_hz
        s.measured_limit_cycle = v.limit_cycle
        s.measured_amplitude_m = v.amplitude_m
        if v.verdict not in (STABLE, None):
            self._first(v.verdict, t, self.speed_mps * 3.6, "measurement", car=self.measured_car())
        self._summarize()
        return True

    # ---- verdict --------------------------------------------------------------
    def _summarize(self):
        s = self.state
        model_bad = s.failure_mode is not None
        meas_bad = s.measured_verdict not in (None, STABLE)
        s.disagreement = None
        if self.gains is not None and s.measured_verdict is not None and model_bad != meas_bad:
            s.disagreement = (f"model says {s.failure_mode or 'stable'}, "
                              f"measurement says {s.measured_verdict}")
        parts = []
        if model_bad:
            s.level = ERROR
            parts.append(f"{s.failure_mode.replace('_', ' ')} (model{_where(s.failure_car, s.failure_frame)})")
        elif meas_bad:
            s.level = ERROR
            parts.append(f"{s.measured_verdict.replace('_', ' ')} (measured"
                         + (f": a limit cycle of {s.measured_amplitude_m * 1e3:.1f} mm at "
                            f"{s.measured_frequency_hz:.2f} Hz)" if s.measured_limit_cycle else ")"))
        elif s.transient_verdict not in (None, "clear"):
            s.level = ERROR
            parts.append(f"gap margin violated: smallest gap {s.min_gap_m * 1e3:.2f} mm at "
                         f"{s.min_gap_magnet}, t = {s.min_gap_time_s:.3f} s (allowed "
                         f"{self.params.min_allowed_gap * 1e3:g} mm)"
                         + ("; the magnet reached the stop" if s.transient_verdict == "contact" else ""))
        elif s.margin_kmh is not None and s.margin_kmh < self.warn_margin:
            s.level = WARN
            parts.append(f"{s.margin_kmh:.1f} km/h below the predicted "
                         f"{s.predicted_mode.replace('_', ' ')} at {s.predicted_critical_speed_kmh:.1f} km/h"
                         + _where(s.predicted_car, s.predicted_frame, "; "))
        else:
            s.level = OK
            if s.predicted_critical_speed_kmh is not None:
                parts.append(f"stable; {s.predicted_mode.replace('_', ' ')} predicted at "
                             f"{s.predicted_critical_speed_kmh:.1f} km/h"
                             f"{_where(s.predicted_car, s.predicted_frame, ', ')} "
                             f"(margin {s.margin_kmh:.1f} km/h)")
            else:
                parts.append("stable")
        past = self._past_text()
        if past and s.level != ERROR:
            parts.append(past)
        if self.gains is None:
            parts.append("no controller declared its gains: judging from measurements only")
            if s.level == OK:
                s.level = WARN
        if s.disagreement:
            parts.append(s.disagreement)
            if s.level == OK:
                s.level = WARN
        s.message = "; ".join(parts)

    def plot_values(self) -> list:
        """The verdict as numbers (``/maglev/monitor/state``, in the order of
        :data:`maglev_interfaces.contract.MONITOR_STATE_NAMES`; NaN where there is none yet)."""
        s = self.state
        nan = float("nan")

        def num(v):
            return nan if v is None else float(v)
        lam = np.asarray(s.eigenvalues)
        re = sorted((float(z.real) for z in lam if z.imag >= 0), reverse=True)
        re = (re + [nan] * 4)[:4]
        return [num(self.speed_mps * 3.6), num(s.predicted_critical_speed_kmh), num(s.margin_kmh),
                num(s.largest_real_part), float(_LEVEL_NUMBER[s.level]), *re]

    def values(self) -> dict:
        s = self.state
        f = s.first_failure
        return {
            "failure_mode": s.failure_mode or "none",
            "largest_real_part_per_s": s.largest_real_part,
            "critical_frequency_hz": s.critical_frequency_hz,
            "predicted_critical_speed_kmh": s.predicted_critical_speed_kmh,
            "predicted_mode": s.predicted_mode,
            "continuous_largest_real_part_per_s": s.continuous_largest_real_part,
            "continuous_critical_speed_kmh": s.continuous_critical_speed_kmh,
            "margin_kmh": s.margin_kmh,
            "speed_kmh": self.speed_mps * 3.6,
            "measured_verdict": s.measured_verdict,
            "measured_growth_rate_per_s": s.measured_growth_rate_per_s,
            "measured_frequency_hz": s.measured_frequency_hz,
            "measured_limit_cycle": s.measured_limit_cycle,
            "measured_amplitude_mm": None if s.measured_amplitude_m is None else s.measured_amplitude_m * 1e3,
            "first_failure_mode": None if f is None else f.mode,
            "first_failure_speed_kmh": None if f is None else f.speed_kmh,
            "first_failure_time_s": None if f is None else f.sim_time_s,
            "first_failure_source": None if f is None else f.source,
            "first_failure_car": None if f is None else f.car,
            "failure_car": s.failure_car, "failure_frame": s.failure_frame,
            "predicted_car": s.predicted_car, "predicted_frame": s.predicted_frame,
            "control_rate_hz": self.control_rate_hz,
            "delay_samples": self.delay_samples,
            "min_gap_mm": None if s.min_gap_m is None else s.min_gap_m * 1e3,
            "min_gap_magnet": s.min_gap_magnet, "min_gap_time_s": s.min_gap_time_s,
            "min_allowed_gap_mm": self.params.min_allowed_gap * 1e3,
            "transient_verdict": s.transient_verdict,
            "past_boundary_status": s.past_status,
            "past_boundary_bifurcation": None if not s.past_table else s.past_table.get("bifurcation"),
            "past_boundary": None if not s.past_table else s.past_table.get("points"),
            "gap_margin_violated": s.transient_verdict in ("margin_violated", "contact"),
            "gains": None if self.gains is None else (
                gains_to_dict(self.gains) if not isinstance(self.gains, tuple)
                else [gains_to_dict(g) for g in self.gains]),
        }
