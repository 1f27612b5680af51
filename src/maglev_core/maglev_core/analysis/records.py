"""What happened in a recorded run: the report of ``maglev analyze``.

Works on the arrays of :class:`maglev_log.log_data.LogData` (any object with
the same attributes), so it needs no file and no ROS.

* **Measured verdict** from the gaps alone, by the rule the monitor and
  ``maglev run`` use (:func:`~maglev_core.analysis.observe.judge`): the dominant
  mode's growth rate and frequency over the judged window, magnet lock when a
  gap reaches the stop.
* **Onset**: for magnet lock the first time a magnet is at the stop; for a
  growing mode the time its growth rate crossed zero for the last time:
  the dominant mode is fitted in sliding 2 s windows (every 0.5 s; for an
  oscillation with a straight line taken out of each window) and the
  crossing interpolated between the last window that did not grow and the
  first of the growing run that lasts to the end (on a speed ramp: where the
  loop lost its damping); its speed is the recorded speed then.
* Missing gap samples (a lossy log) are filled by linear interpolation onto
  the control period before the fit, and counted.
* **Monitor**: the first failure the online monitor reported (mode, speed,
  sim time) and its last prediction, when its diagnostics are in the log.
* **Ride** (when the log carries a guideway, ``/maglev/guideway``, and the car
  body's accelerations, ``/maglev/car_body``): acceleration RMS, Sperling W_z and
  ISO 2631-1 a_w at the car body's centre and ends
  (:func:`maglev_core.ride.indices.indices_from_signal`), after the first
  ``RIDE_SKIP_S`` (the start-up transient), up to a magnet's contact with the stop.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from maglev_core import jsonio
from maglev_core.analysis.event import gap_transient
from maglev_core.analysis.observe import (GROWTH_TOL, MAGNET_LOCK, STABLE, STATIC, dominant_mode,
                                 judge_record)

SKIP_S = 1.0
#: start-up transient left out of the ride indices, s
RIDE_SKIP_S = 2.0
ONSET_WINDOW_S = 2.0
ONSET_STEP_S = 0.5


@dataclass
class LogReport:
    """The findings of one log (SI units; speeds also in km/h)."""

    log: str
    duration_s: float
    samples: int
    failure_mode: str                      # stable | dynamic_instability | static_instability | magnet_lock
    onset_time_s: float | None
    onset_speed_kmh: float | None
    growth_rate_per_s: float | None
    frequency_hz: float | None
    final_speed_kmh: float | None
    max_speed_kmh: float | None
    max_gap_deviation_m: float
    min_gap_m: float
    locked_magnets: list
    contact_time_s: float | None
    judged_window_s: list | None
    monitor_first_failure: dict | None
    monitor_prediction: dict | None
    gains: dict
    counts: dict
    truncated: bool
    missing_samples: int = 0
    bad_messages: int = 0
    notes: list = field(default_factory=list)
    #: ride indices when the log carries a guideway: {"window_s", "guideway_rms_m", "points": {
    #: name: {"x_m", "accel_rms_mps2", "sperling_wz", "iso_aw_mps2"}}}, else None
    ride: dict | None = None
    #: the plant's loop declaration (control rate, delay, vehicle file, model); {} in a log
    #: recorded before it existed
    loop: dict = field(default_factory=dict)
    #: the largest gap deviation within the judged window (m; None without one): the size of
    #: the mode judged, not of a start-up transient
    window_gap_deviation_m: float | None = None
    #: the smallest gap, where and when, and its verdict against the vehicle's allowed minimum
    #: (analysis.event.gap_transient); None when no allowed minimum was given
    transient: dict | None = None
    #: the judged oscillation is a sustained cycle larger than observe.LIMIT_CYCLE_FRACTION of the
    #: gap (a dynamic instability by its amplitude), and its amplitude at the window's end (m)
    limit_cycle: bool = False
    cycle_amplitude_m: float | None = None
    #: what the run did past its boundary, in the words of analysis.beyond (:func:`measured_outcome`);
    #: None for a stable run
    measured_outcome: dict | None = None
    #: what the fault isolation of the monitor finds in the log (analysis.fault_isolation): part,
    #: kind, estimate, detected_t_s, onset_t_s each; and whether it could judge (``"on"``) or why not
    faults: list = field(default_factory=list)
    fault_detection: str = "not run"

    def to_dict(self) -> dict:
        return asdict(self)

    def to_json(self) -> str:
        return jsonio.dumps(self.to_dict(), indent=1, default=_json_default)

    def to_markdown(self, plots=()) -> str:
        def f(v, fmt="{:.1f}", unit=""):
            return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v) + unit
        mode = self.failure_mode.replace("_", " ")
        lines = [f"# Run report: {self.log}", "",
                 f"**Outcome: {mode}**"
                 + (f" from t = {f(self.onset_time_s, '{:.2f}', ' s')} at "
                    f"{f(self.onset_speed_kmh, unit=' km/h')}" if self.failure_mode != STABLE else ""),
                 "", "| quantity | value |", "| --- | --- |",
                 f"| duration (sim) | {f(self.duration_s, '{:.2f}', ' s')} ({self.samples} gap samples) |",
                 f"| measured failure mode | {mode}"
                 + (f" (a limit cycle of {self.cycle_amplitude_m * 1e3:.2f} mm)" if self.limit_cycle else "")
                 + " |",
                 f"| onset time | {f(self.onset_time_s, '{:.3f}', ' s')} |",
                 f"| onset speed | {f(self.onset_speed_kmh, unit=' km/h')} |",
                 f"| growth rate of the dominant mode | {f(self.growth_rate_per_s, '{:+.4f}', ' 1/s')} |",
                 f"| frequency of the dominant mode | {f(self.frequency_hz, '{:.2f}', ' Hz')} |",
                 f"| judged window | {'–' if not self.judged_window_s else '%.2f–%.2f s' % tuple(self.judged_window_s)} |",
                 f"| final / highest speed | {f(self.final_speed_kmh)} / {f(self.max_speed_kmh, unit=' km/h')} |",
                 f"| largest gap deviation | {f(self.max_gap_deviation_m * 1e3, '{:.3f}', ' mm')} |",
                 f"| smallest gap | {f(self.min_gap_m * 1e3, '{:.3f}', ' mm')}"
                 + ("" if not self.transient else
                    f" at {self.transient['worst_magnet_name']}, t = {self.transient['t_min_gap_s']:.3f} s: "
                    f"{self.transient['verdict'].replace('_', ' ')} (allowed "
                    f"{self.transient['min_allowed_gap_mm']:g} mm)") + " |",
                 f"| magnets at the stop | {', '.join(self.locked_magnets) or 'none'}"
                 f"{'' if self.contact_time_s is None else ' (first contact t = %.3f s)' % self.contact_time_s} |"]
        o = self.measured_outcome
        if o:
            lines.append(f"| past the boundary (measured) | {outcome_text(o)} |")
        m = self.monitor_first_failure
        if m:
            lines.append(f"| monitor: first failure | {m.get('mode', '').replace('_', ' ')} at "
                         f"{f(m.get('speed_kmh'), unit=' km/h')}, t = {f(m.get('time_s'), '{:.3f}', ' s')} "
                         f"({m.get('source')}) |")
        p = self.monitor_prediction
        if p:
            lines.append(f"| monitor: predicted critical speed | {f(p.get('predicted_critical_speed_kmh'), unit=' km/h')}"
                         f" ({(p.get('predicted_mode') or '').replace('_', ' ')}) |")
            if p.get("past_boundary"):
                pts = ", ".join(
                    f"{q.get('outcome', '?').replace('_', ' ')}"
                    + (f" of {q['amplitude_mm']:.1f} mm" if q.get("outcome") == "limit_cycle"
                       and isinstance(q.get("amplitude_mm"), (int, float)) else "")
                    + f" at {q.get('speed_ratio', '?')} v*" for q in p["past_boundary"] if isinstance(q, dict))
                lines.append(f"| monitor: past the boundary (nonlinear model) | {pts}"
                             + (f" ({p['past_boundary_bifurcation']})" if p.get("past_boundary_bifurcation") else "")
                             + " |")
        if self.gains:
            g = next(iter(self.gains.values()))
            rate = (self.loop or g).get("control_rate_hz")
            lines.append(f"| declared gains (frame 1) | {g.get('law', '')} kp = {g.get('kp')}, kd = {g.get('kd')}"
                         f"{', ki = ' + str(g.get('ki')) if g.get('ki') else ''}, {rate} Hz |")
        if self.ride:
            lines += ["", "## Ride (car body, vertical)", "",
                      f"Over {self.ride['window_s'][0]:.2f}–{self.ride['window_s'][1]:.2f} s; guideway RMS "
                      f"under the magnets {self.ride['guideway_rms_m'] * 1e3:.3f} mm.", "",
                      "| point | x (m) | acceleration RMS (m/s²) | Sperling W_z | ISO 2631-1 a_w (m/s²) |",
                      "| --- | ---: | ---: | ---: | ---: |"]
            for name, r in self.ride["points"].items():
                lines.append(f"| {name} | {r['x_m']:+.3f} | {r['accel_rms_mps2']:.4f} | {r['sperling_wz']:.3f} | "
                             f"{r['iso_aw_mps2']:.4f} |")
        lines += ["", "## Messages in the log", "", "| topic | messages |", "| --- | ---: |"]
        lines += [f"| `{k}` | {v} |" for k, v in sorted(self.counts.items())]
        if self.truncated:
            lines += ["", "The log is truncated (the recorder did not close it): read up to its last "
                      "complete chunk."]
        if self.notes:
            lines += ["", "## Notes", ""] + [f"- {n}" for n in self.notes]
        if plots:
            lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in plots]
        return "\n".join(lines) + "\n"


@dataclass
class TrainLogReport:
    """The findings of a train's log: one :class:`LogReport` per car, and the train's outcome:
    the failure of the car whose gaps moved most in its judged window among the cars that fail
    (in a coupled train every car shows the mode; the car it is of moves most), else stable."""

    log: str
    cars: list                  # [(car i, LogReport)], car 1 first

    @property
    def n_cars(self) -> int:
        return len(self.cars)

    @property
    def failure_car(self) -> int | None:
        bad = [(r.window_gap_deviation_m if r.window_gap_deviation_m is not None else r.max_gap_deviation_m, i)
               for i, r in self.cars if r.failure_mode != STABLE]
        return max(bad)[1] if bad else None

    @property
    def main(self) -> LogReport:
        """The report of the failing car (car 1 when the train is stable)."""
        car = self.failure_car or self.cars[0][0]
        return next(r for i, r in self.cars if i == car)

    def __getattr__(self, name):
        # the digest's quantities (failure_mode, onset, growth, frequency, ride) are the failing car's
        if name.startswith("_") or name in ("log", "cars"):
            raise AttributeError(name)
        return getattr(self.main, name)

    def to_dict(self) -> dict:
        m = self.main
        return {"log": self.log, "n_cars": self.n_cars, "failure_mode": m.failure_mode,
                "failure_car": self.failure_car, "onset_time_s": m.onset_time_s,
                "onset_speed_kmh": m.onset_speed_kmh, "growth_rate_per_s": m.growth_rate_per_s,
                "frequency_hz": m.frequency_hz, "measured_outcome": m.measured_outcome,
                "cars": [{"car": i, **r.to_dict()} for i, r in self.cars]}

    def to_json(self) -> str:
        return jsonio.dumps(self.to_dict(), indent=1, default=_json_default)

    def to_markdown(self, plots=()) -> str:
        m, fc = self.main, self.failure_car
        mode = m.failure_mode.replace("_", " ")
        lines = [f"# Run report: {self.log} (a train of {self.n_cars} cars)", "",
                 f"**Outcome: {mode}**" + (f", car {fc} moving most" if fc else ""), "",
                 "| car | measured failure mode | onset speed (km/h) | growth (1/s) | frequency (Hz) | "
                 "largest gap deviation in the judged window (mm) |", "| ---: | --- | ---: | ---: | ---: | ---: |"]
        for i, r in self.cars:
            f = lambda v, fmt: "–" if v is None else fmt.format(v)  # noqa: E731
            lines.append(f"| {i} | {r.failure_mode.replace('_', ' ')} | {f(r.onset_speed_kmh, '{:.1f}')} | "
                         f"{f(r.growth_rate_per_s, '{:+.4f}')} | {f(r.frequency_hz, '{:.2f}')} | "
                         f"{f(r.window_gap_deviation_m and r.window_gap_deviation_m * 1e3, '{:.3f}')} |")
        for i, r in self.cars:
            own = [p for p in plots if p.startswith(f"car{i}_")]
            body = r.to_markdown(own).split("\n", 1)[1]       # without its title
            lines += ["", f"## Car {i}", body.replace("\n## ", "\n### ")]
        return "\n".join(lines) + "\n"


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


def _text(v):
    """A diagnostics value that may be absent ("None", "") as a string or None."""
    return None if v in (None, "", "None", "none") else str(v)


def _json_list(v):
    """A diagnostics value holding a JSON list (the monitor's past_boundary), or None; a value that
    is no JSON list is left out (it is data, never code)."""
    if v in (None, "", "None"):
        return None
    try:
        out = json.loads(v)
    except (TypeError, ValueError):
        return None
    return out if isinstance(out, list) else None


def _num(v):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def growth_track(t, dev, window_s=ONSET_WINDOW_S, step_s=ONSET_STEP_S, skip_s=SKIP_S, detrend=False):
    """(window centres, growth rate of the dominant mode in each window; NaN: no fit).

    ``detrend``: take a straight line out of each window first. For an oscillating mode
    this removes the slow drift of the equilibrium on a speed ramp, which otherwise
    passes for a slowly growing mode once the oscillation has decayed to its size."""
    starts = np.arange(t[0] + skip_s, t[-1] - window_s + 1e-9, step_s)
    centres, rates = [], []
    for a in starts:
        lo, hi = np.searchsorted(t, [a, a + window_s])
        tt, x = t[lo:hi], dev[lo:hi]
        if detrend and len(tt) > 2:
            A = np.column_stack([np.ones_like(tt), tt - tt[0]])
            x = x - A @ np.linalg.lstsq(A, x, rcond=None)[0]
        est = dominant_mode(tt, x)
        centres.append(a + 0.5 * window_s)
        rates.append(np.nan if est is None else est.growth_rate_per_s)
    return np.array(centres), np.array(rates)


def growth_onset(t, dev, growth_tol=GROWTH_TOL, oscillating=True):
    """Sim time where the growth rate last crossed zero (None: no such crossing found)."""
    tc, r = growth_track(t, dev, detrend=oscillating)
    if not len(tc) or not np.isfinite(r[-1]) or r[-1] <= growth_tol:
        return None
    i = len(r) - 1                    # the growing run that lasts to the end
    while i > 0 and (not np.isfinite(r[i - 1]) or r[i - 1] > 0.0):
        i -= 1
    if i == 0:
        return float(tc[0])           # growing from the first window on
    r0, r1 = r[i - 1], r[i]
    return float(tc[i - 1] + (tc[i] - tc[i - 1]) * (0.0 - r0) / (r1 - r0)) if r1 != r0 else float(tc[i])


#: the onset of a growing oscillation from its envelope: a Gaussian band of this half-width (Hz)
#: about the mode's frequency, the envelope smoothed over ENVELOPE_SMOOTH_S, the ends of the record
#: (ENVELOPE_EDGE_S each) left out of the search (the filter's edges)
ENVELOPE_BAND_HZ = 0.4
ENVELOPE_SMOOTH_S = 0.5
ENVELOPE_EDGE_S = 2.0


def envelope_onset(t, dev, frequency_hz, band_hz=ENVELOPE_BAND_HZ, smooth_s=ENVELOPE_SMOOTH_S,
                   edge_s=ENVELOPE_EDGE_S):
    """Sim time where an oscillation at ``frequency_hz`` starts to grow for good: the minimum of
    its envelope (the RMS over the magnets of the band-passed gaps' analytic amplitude). On a
    slow speed ramp d(ln A)/dt is the growth rate of the mode, so the envelope is least where the
    growth rate crosses zero: where the eigenvalue crosses, not where a fit of the growth first
    sees it (which needs the oscillation grown well above the rest: 4 % late on the demo). None
    when the envelope does not grow from its minimum to the end, or the record is too short."""
    from scipy.signal import hilbert
    t = np.asarray(t, dtype=float)
    x = np.asarray(dev, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    n = len(t)
    if n < 16 or not frequency_hz or frequency_hz <= 0 or t[-1] - t[0] < 3 * edge_s:
        return None
    dt = float(np.median(np.diff(t)))
    f = np.fft.rfftfreq(n, dt)
    H = np.exp(-0.5 * ((f - frequency_hz) / band_hz) ** 2)
    xb = np.fft.irfft(np.fft.rfft(x - x.mean(axis=0), axis=0) * H[:, None], n=n, axis=0)
    env = np.sqrt(np.mean(np.abs(hilbert(xb, axis=0)) ** 2, axis=1))
    k = max(1, int(round(smooth_s / dt)))
    env = np.convolve(env, np.ones(k) / k, mode="same")
    inside = (t >= t[0] + edge_s) & (t <= t[-1] - edge_s)
    idx = np.flatnonzero(inside)
    if len(idx) < 3:
        return None
    i = idx[int(np.argmin(env[idx]))]
    if i == idx[0] or i == idx[-1] or env[idx[-1]] < 1.05 * env[i]:
        return None                 # no minimum inside, or no growth after it
    return float(t[i])


def _uniform(t, g):
    """The samples on an even grid of the median step (linear interpolation of gaps)."""
    dt = float(np.median(np.diff(t)))
    n = int(round((t[-1] - t[0]) / dt)) + 1
    if n <= len(t):
        return t, g, 0
    tg = t[0] + dt * np.arange(n)
    gg = np.column_stack([np.interp(tg, t, g[:, i]) for i in range(g.shape[1])])
    return tg, gg, n - len(t)


def ride_from_log(data, points: dict, skip_s: float = RIDE_SKIP_S, end_s: float | None = None):
    """Ride indices of a log with a guideway (see the module docstring), or None.

    ``points``: name -> x (m, front positive) of the car-body points to judge.
    """
    from maglev_core.ride.indices import indices_from_signal
    tg = np.asarray(getattr(data, "t_guideway", np.zeros(0)))
    tb = np.asarray(getattr(data, "t_body", np.zeros(0)))
    if not len(tg) or len(tb) < 8:
        return None
    acc = np.asarray(data.body_accel, float)
    t0 = tb[0] + skip_s
    t1 = tb[-1] if end_s is None else min(tb[-1], end_s)
    sel = (tb >= t0) & (tb <= t1) & np.all(np.isfinite(acc), axis=1)
    t, a = tb[sel], acc[sel]
    if len(t) < 8:
        return None
    gsel = (tg >= t[0]) & (tg <= t[-1])
    r = np.asarray(data.guideway_r)[gsel] if np.any(gsel) else np.asarray(data.guideway_r)
    out = {"window_s": [float(t[0]), float(t[-1])],
           "guideway_rms_m": float(np.sqrt(np.nanmean((r - np.nanmean(r, axis=0)) ** 2))) if len(r) else None,
           "points": {}}
    for name, x in points.items():
        ix = indices_from_signal(t, a[:, 0] + float(x) * a[:, 1])
        out["points"][name] = {"x_m": float(x), **ix.to_dict()}
    return out


def measured_outcome(verdict, onset_time_s) -> dict | None:
    """What a recorded run did past its boundary, in the words of :mod:`maglev_core.analysis.beyond`:
    ``contact`` (a dynamic instability or a magnet lock that reached the stop) or ``drifts`` (the
    static instability to the stop), with ``contact_time_s``, ``time_to_contact_s`` from the onset
    and the first ``magnet`` at the stop; ``limit_cycle`` with ``amplitude_mm`` and ``frequency_hz``;
    or ``growing``: the log ended while the instability still grew (its ``growth_rate_per_s``), before
    it settled on either. None for a stable run. ``verdict``: :func:`analysis.observe.judge_record`'s."""
    if verdict.verdict == STABLE:
        return None
    out = {"outcome": None, "frequency_hz": verdict.frequency_hz, "growth_rate_per_s": verdict.growth_rate_per_s,
           "amplitude_mm": None, "contact_time_s": None, "time_to_contact_s": None, "magnet": None}
    if verdict.contact_time_s is not None:
        out["outcome"] = "drifts" if verdict.verdict == STATIC else "contact"
        out["contact_time_s"] = float(verdict.contact_time_s)
        if onset_time_s is not None:
            out["time_to_contact_s"] = float(verdict.contact_time_s - onset_time_s)
        out["magnet"] = verdict.locked_magnets[0] if verdict.locked_magnets else None
    elif verdict.limit_cycle:
        out["outcome"] = "limit_cycle"
        out["amplitude_mm"] = None if verdict.amplitude_m is None else 1e3 * float(verdict.amplitude_m)
    else:
        out["outcome"] = "growing"
    return out


def outcome_text(o) -> str:
    if o["outcome"] == "limit_cycle":
        return (f"a limit cycle of {o['amplitude_mm']:.2f} mm"
                + ("" if o["frequency_hz"] is None else f" at {o['frequency_hz']:.2f} Hz"))
    if o["outcome"] in ("contact", "drifts"):
        return (("drifts to the stop" if o["outcome"] == "drifts" else "contact")
                + f" at t = {o['contact_time_s']:.3f} s"
                + ("" if o["time_to_contact_s"] is None else f", {o['time_to_contact_s']:.2f} s after the onset")
                + ("" if not o["magnet"] else f" ({o['magnet']})"))
    return "still growing when the log ends" + (
        "" if o["growth_rate_per_s"] is None else f" ({o['growth_rate_per_s']:+.3f} 1/s)")


def analyze(data, nominal_gap_m: float, stop_gap_m: float = 0.0, window_s: float | None = None,
            ride_points: dict | None = None, min_allowed_gap_m: float | None = None) -> LogReport:
    """The report of a log. ``window_s`` (default: the last 30 % of the record, at most
    6 s, when the speed changes; everything after the first 2 s at constant speed).
    ``ride_points`` (name -> x, m) are the car-body points of the ride indices (default:
    the centre only) when the log carries a guideway."""
    t, g = np.asarray(data.t), np.asarray(data.gaps)
    notes = []
    if len(t) < 2:
        raise ValueError(f"{data.path}: fewer than two gap samples; nothing to analyse")
    t, g, missing = _uniform(t, g)
    if missing:
        notes.append(f"{missing} gap samples ({100.0 * missing / len(t):.1f} %) are missing from the log "
                     "and were interpolated for the fit")
    sp = np.asarray(data.speed_mps, float)
    varying = len(sp) > 1 and float(np.ptp(sp)) > 1e-6
    # the one rule of maglev run, maglev analyze and the monitor
    v = judge_record(t, g, nominal_gap_m, varying, names=data.names, stop_gap=stop_gap_m,
                     window_s=window_s)
    dev = g - nominal_gap_m
    onset = v.onset_time_s
    if v.verdict not in (STABLE, MAGNET_LOCK):
        end = len(t) if v.contact_time_s is None else int(np.searchsorted(t, v.contact_time_s))
        onset = None
        if v.verdict != STATIC and varying and v.frequency_hz:
            # on a speed ramp: where the oscillation's envelope is least (the crossing)
            onset = envelope_onset(t[:end], dev[:end], v.frequency_hz)
        if onset is None:
            onset = growth_onset(t[:end], dev[:end], oscillating=v.verdict != STATIC)
        if onset is None:
            onset = float(v.window_s[0]) if v.window_s else None
    if (v.verdict == MAGNET_LOCK and v.growth_rate_per_s is not None and v.frequency_hz is not None
            and v.growth_rate_per_s > GROWTH_TOL and v.frequency_hz >= 0.5):
        notes.append(f"a {v.frequency_hz:.2f} Hz oscillation growing at {v.growth_rate_per_s:+.3f} 1/s preceded "
                     f"the contact at t = {v.contact_time_s:.3f} s: if the model says F_m0 > 0 there (see the "
                     "monitor), this was a dynamic instability that ended at the stop")
    onset_speed = None
    if onset is not None:
        s = data.speed_at(onset)
        onset_speed = None if s is None else s * 3.6
    first, pred = None, None
    for tt, level, msg, vals in data.monitor:
        mode = vals.get("first_failure_mode")
        if first is None and mode not in (None, "", "None", "none"):
            first = {"mode": mode, "speed_kmh": _num(vals.get("first_failure_speed_kmh")),
                     "time_s": _num(vals.get("first_failure_time_s")),
                     "source": vals.get("first_failure_source")}
    if data.monitor:
        vals = data.monitor[-1][3]
        pred = {"predicted_critical_speed_kmh": _num(vals.get("predicted_critical_speed_kmh")),
                "predicted_mode": vals.get("predicted_mode"),
                "margin_kmh": _num(vals.get("margin_kmh")),
                "largest_real_part_per_s": _num(vals.get("largest_real_part_per_s")),
                "past_boundary_bifurcation": _text(vals.get("past_boundary_bifurcation")),
                "past_boundary": _json_list(vals.get("past_boundary")),
                "message": data.monitor[-1][2]}
    if first and first["mode"] != v.verdict:
        notes.append(f"the monitor reported {first['mode'].replace('_', ' ')} while the gaps show "
                     f"{v.verdict.replace('_', ' ')}")
    if not data.monitor:
        notes.append("no monitor diagnostics in the log: the report is from the measurements only")
    if getattr(data, "duplicates_dropped", 0):
        notes.append(f"{data.duplicates_dropped} re-published gap samples (same stamp) counted once")
    if getattr(data, "bad_messages", 0):
        notes.append(f"{data.bad_messages} messages did not parse as their type and were left out")
    if getattr(data, "damaged", None):
        notes.append(f"part of the log could not be read: {data.damaged}")
    ride = ride_from_log(data, ride_points or {"centre": 0.0}, end_s=v.contact_time_s)
    if ride is None and len(getattr(data, "t_guideway", ())):
        notes.append(f"the log carries a guideway but no ride indices: fewer than 8 car-body samples "
                     f"after the first {RIDE_SKIP_S:g} s (before any contact with the stop)")
    return LogReport(
        log=str(data.path), duration_s=float(t[-1] - t[0]), samples=int(len(data.t)),
        failure_mode=v.verdict, onset_time_s=onset, onset_speed_kmh=onset_speed,
        growth_rate_per_s=v.growth_rate_per_s, frequency_hz=v.frequency_hz,
        final_speed_kmh=None if not len(sp) else float(sp[-1] * 3.6),
        max_speed_kmh=None if not len(sp) else float(np.max(sp) * 3.6),
        max_gap_deviation_m=float(np.max(np.abs(dev))), min_gap_m=float(np.min(g)),
        window_gap_deviation_m=(None if not v.window_s else float(np.max(np.abs(
            dev[(t >= v.window_s[0]) & (t <= v.window_s[1])]), initial=0.0))),
        locked_magnets=list(v.locked_magnets), contact_time_s=v.contact_time_s,
        judged_window_s=None if v.window_s is None else list(v.window_s),
        monitor_first_failure=first, monitor_prediction=pred, gains=dict(data.gains), loop=dict(getattr(data, "loop", {}) or {}),
        counts=dict(data.counts), truncated=bool(data.truncated), missing_samples=int(missing),
        bad_messages=int(getattr(data, "bad_messages", 0)), notes=notes,
        ride=ride, limit_cycle=v.limit_cycle, cycle_amplitude_m=v.amplitude_m if v.limit_cycle else None,
        measured_outcome=measured_outcome(v, onset),
        transient=(None if min_allowed_gap_m is None else
                              gap_transient(t, g, data.names, min_allowed_gap_m)))
