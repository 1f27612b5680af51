"""What happened in a recorded run: the report of ``maglev analyze``.

Works on the arrays of :class:`maglev_sim.log_data.LogData` (any object with
the same attributes), so it needs no file and no ROS.

* **Measured verdict** from the gaps alone, by the rule the monitor and
  ``maglev run`` use (:func:`~maglev_sim.core.observe.judge`): the dominant
  mode's growth rate and frequency over the judged window, magnet lock when a
  gap reaches the stop.
* **Onset**: for magnet lock the first time a magnet is at the stop; for a
  growing mode the time the envelope of the gap deviation (largest |delta -
  delta_0| over the 16 magnets in 0.5 s bins) is smallest after the initial
  transient, i.e. where the motion stopped decaying; its speed is the
  recorded speed then.
* **Monitor**: the first failure the online monitor reported (mode, speed,
  sim time) and its last prediction, when its diagnostics are in the log.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .observe import MAGNET_LOCK, STABLE, judge

#: judged like ``maglev run``: a growing fit counts once it exceeds 20 um and has grown
MIN_AMPLITUDE_M = 2.0e-5
ENVELOPE_BIN_S = 0.5
SKIP_S = 1.0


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
    judged_window_s: list | None
    monitor_first_failure: dict | None
    monitor_prediction: dict | None
    gains: dict
    counts: dict
    truncated: bool
    notes: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, default=_json_default)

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
                 f"| measured failure mode | {mode} |",
                 f"| onset time | {f(self.onset_time_s, '{:.3f}', ' s')} |",
                 f"| onset speed | {f(self.onset_speed_kmh, unit=' km/h')} |",
                 f"| growth rate of the dominant mode | {f(self.growth_rate_per_s, '{:+.4f}', ' 1/s')} |",
                 f"| frequency of the dominant mode | {f(self.frequency_hz, '{:.2f}', ' Hz')} |",
                 f"| judged window | {'–' if not self.judged_window_s else '%.2f–%.2f s' % tuple(self.judged_window_s)} |",
                 f"| final / highest speed | {f(self.final_speed_kmh)} / {f(self.max_speed_kmh, unit=' km/h')} |",
                 f"| largest gap deviation | {f(self.max_gap_deviation_m * 1e3, '{:.3f}', ' mm')} |",
                 f"| smallest gap | {f(self.min_gap_m * 1e3, '{:.3f}', ' mm')} |",
                 f"| magnets at the stop | {', '.join(self.locked_magnets) or 'none'} |"]
        m = self.monitor_first_failure
        if m:
            lines.append(f"| monitor: first failure | {m.get('mode', '').replace('_', ' ')} at "
                         f"{f(m.get('speed_kmh'), unit=' km/h')}, t = {f(m.get('time_s'), '{:.3f}', ' s')} "
                         f"({m.get('source')}) |")
        p = self.monitor_prediction
        if p:
            lines.append(f"| monitor: predicted critical speed | {f(p.get('predicted_critical_speed_kmh'), unit=' km/h')}"
                         f" ({(p.get('predicted_mode') or '').replace('_', ' ')}) |")
        if self.gains:
            g = next(iter(self.gains.values()))
            lines.append(f"| declared gains (frame 1) | {g.get('law', '')} kp = {g.get('kp')}, kd = {g.get('kd')}"
                         f"{', ki = ' + str(g.get('ki')) if g.get('ki') else ''}, {g.get('control_rate_hz')} Hz |")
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


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


def _num(v):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def envelope(t, dev, bin_s=ENVELOPE_BIN_S):
    """(bin centres, largest |dev| over all columns per bin)."""
    if len(t) < 2:
        return np.asarray(t, float), np.max(np.abs(dev), axis=1) if len(t) else np.zeros(0)
    nb = max(1, int((t[-1] - t[0]) // bin_s))      # full bins only: a short last bin would
    edges = t[0] + bin_s * np.arange(nb)          # understate the envelope
    sel = t < t[0] + nb * bin_s
    idx = np.clip(np.searchsorted(edges, t[sel], side="right") - 1, 0, nb - 1)
    peak = np.max(np.abs(dev[sel]), axis=1)
    env = np.zeros(nb)
    np.maximum.at(env, idx, peak)
    return edges + 0.5 * bin_s, env


def growth_onset(t, dev, skip_s=SKIP_S):
    """Sim time at which the deviation envelope is smallest after ``skip_s``."""
    tc, env = envelope(t, dev)
    sel = tc >= t[0] + skip_s
    if sel.sum() < 2:
        return None
    i = int(np.argmin(env[sel]))
    return float(tc[sel][i])


def analyze(data, nominal_gap_m: float, stop_gap_m: float = 0.0, window_s: float | None = None) -> LogReport:
    """The report of a log. ``window_s`` (default: the last 30 % of the record, at most
    6 s, when the speed changes; everything after the first 2 s at constant speed)."""
    t, g = np.asarray(data.t), np.asarray(data.gaps)
    notes = []
    if len(t) < 2:
        raise ValueError(f"{data.path}: fewer than two gap samples; nothing to analyse")
    sp = np.asarray(data.speed_mps, float)
    varying = len(sp) > 1 and float(np.ptp(sp)) > 1e-6
    if window_s is None and varying:
        window_s = min(6.0, 0.3 * float(t[-1] - t[0]))
    v = judge(t, g, nominal_gap_m, names=data.names, stop_gap=stop_gap_m, window_s=window_s,
              min_amplitude_m=MIN_AMPLITUDE_M)
    dev = g - nominal_gap_m
    onset = v.onset_time_s
    if v.verdict not in (STABLE, MAGNET_LOCK):
        onset = growth_onset(t, dev)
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
                "message": data.monitor[-1][2]}
    if first and first["mode"] != v.verdict:
        notes.append(f"the monitor reported {first['mode'].replace('_', ' ')} while the gaps show "
                     f"{v.verdict.replace('_', ' ')}")
    if not data.monitor:
        notes.append("no monitor diagnostics in the log: the report is from the measurements only")
    if getattr(data, "duplicates_dropped", 0):
        notes.append(f"{data.duplicates_dropped} re-published gap samples (same stamp) counted once")
    return LogReport(
        log=str(data.path), duration_s=float(t[-1] - t[0]), samples=int(len(t)),
        failure_mode=v.verdict, onset_time_s=onset, onset_speed_kmh=onset_speed,
        growth_rate_per_s=v.growth_rate_per_s, frequency_hz=v.frequency_hz,
        final_speed_kmh=None if not len(sp) else float(sp[-1] * 3.6),
        max_speed_kmh=None if not len(sp) else float(np.max(sp) * 3.6),
        max_gap_deviation_m=float(np.max(np.abs(dev))), min_gap_m=float(np.min(g)),
        locked_magnets=list(v.locked_magnets),
        judged_window_s=None if v.window_s is None else list(v.window_s),
        monitor_first_failure=first, monitor_prediction=pred, gains=dict(data.gains),
        counts=dict(data.counts), truncated=bool(data.truncated), notes=notes)
