"""Judging stability from measured gap signals (no model needed).

:func:`dominant_mode` fits a few exponentially damped sinusoids to a window
of multi-channel gap data (Prony's method: a linear predictor shared by all
channels, its roots, then each root's amplitude by least squares) and returns
the mode with the largest amplitude at the end of the window: its growth
rate (1/s) and frequency (Hz).

:func:`judge` turns a record into a verdict: ``magnet_lock`` if any gap
reached the mechanical stop (with the growth and frequency of the approach),
``dynamic_instability`` for a growing oscillation, or a sustained one larger than
:data:`LIMIT_CYCLE_FRACTION` of the gap whatever its growth (a limit cycle: ``limit_cycle``
with its amplitude), ``static_instability`` for a growing drift (or an oscillation
slower than ``static_frequency_hz``: with integral action the static mode
oscillates slowly, paper Fig. 10b), else ``stable``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maglev_core.modes import DYNAMIC, MAGNET_LOCK, STABLE, STATIC  # noqa: F401 (re-exported)
from maglev_core.model.plant import STOP_TOLERANCE_M

#: Unstable modes slower than this count as static (Hz).
STATIC_FREQUENCY_HZ = 0.5
#: Growth rates within +-this are "not growing" (1/s).
GROWTH_TOL = 0.004
#: A measured growing mode counts once the gap deviation exceeds this (m) and has grown
#: over the window: the rule of the monitor, ``maglev run`` and ``maglev analyze``.
MIN_AMPLITUDE_M = 2.0e-5
#: A sustained oscillation whose amplitude (half its peak-to-peak, the largest of the magnets, at
#: the end of the judged window) exceeds this fraction of the nominal gap is a dynamic instability
#: whatever its growth in the window: a limit cycle, the saturated end of one (issue 25: a 3 Hz
#: cycle between 0.75 and 20.8 mm fits with growth -0.03 1/s). A quarter of the gap: 2.5 mm of
#: TR08's 10 mm, ten times the plant's tolerance of the stop.
LIMIT_CYCLE_FRACTION = 0.25
#: ... sustained: its amplitude (half the peak-to-peak over 1.5 periods or an eighth of the
#: window, whichever is longer) at the window's end is not smaller than the largest it had in the
#: window by more than this rate (1/s). The fitted growth rate cannot say it: a saturated cycle is no sinusoid,
#: and over 4 s its fit decays at -0.075 1/s. A lightly damped ring after a pulse (-0.12 1/s at
#: 400 km/h, C_L 0.6) is a transient, however large.
LIMIT_CYCLE_DECAY = 0.05
#: On a speed profile the gaps follow the changing load (a smooth, forced drift that grows as
#: a static boundary comes near: the slow mode's gain rises). That drift is a polynomial of
#: this order over a window and is removed before a mode counts as a divergence, so that a
#: measured failure means the loop itself diverges, not that it follows its load.
RAMP_TREND_ORDER = 2


def trend_order(speed_varies: bool) -> int:
    """The trend a judged window is cleared of: :data:`RAMP_TREND_ORDER` on a speed profile,
    none at constant speed (where there is no forced drift to remove)."""
    return RAMP_TREND_ORDER if speed_varies else 0


def judged_window_s(duration_s: float, speed_varies: bool):
    """The window a whole record is judged over: None (everything after the initial
    transient) at constant speed; on a speed profile the end of the record, 30 % of it
    and at most 6 s, since the loop changes as the speed does."""
    return min(6.0, 0.3 * float(duration_s)) if speed_varies else None


@dataclass(frozen=True)
class ModeEstimate:
    growth_rate_per_s: float
    frequency_hz: float
    amplitude: float          # of the mode at the window end, m (RMS over channels)
    fit_residual: float       # relative RMS residual of the fit


def _decimate(t, x, max_rate_hz):
    """Block means of ``step`` samples: a FIR low-pass that keeps exponentials exponential
    (z -> z^step) and stops faster content from aliasing into the fit."""
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    if not dt > 0:
        raise ValueError("sample times must increase")
    step = max(1, int(round(1.0 / (max_rate_hz * dt))))
    n = (len(t) // step) * step
    if step == 1 or n == 0:
        return t, x, dt
    xb = x[:n].reshape(n // step, step, *x.shape[1:]).mean(axis=1)
    return t[:n:step], xb, dt * step


def dominant_mode(t, x, order: int = 8, sample_rate_hz: float = 50.0,
                  trend: int = 0) -> ModeEstimate | None:
    """Dominant exponential mode of the signals ``x`` (n samples x m channels).

    With ``trend`` = p > 0 the signals are taken as a polynomial of order p per channel plus
    exponential modes: the modes' roots come from the (p+1)-th difference of the signals,
    which annihilates the polynomial and keeps exponentials exponential, and their
    amplitudes from a least-squares fit of the signals on the polynomial and the modes
    together. A forced drift that follows a changing load is then no mode at all.

    Returns None when the window is too short or flat.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if len(t) < 4:
        return None
    t, x, h = _decimate(t, x, sample_rate_hz)
    n, m = x.shape
    scale = float(np.max(np.abs(x)))
    if n - (trend + 1 if trend > 0 else 0) < 3 * order or scale == 0.0 or not math.isfinite(scale):
        return None
    x = x / scale
    y = np.diff(x, n=trend + 1, axis=0) if trend > 0 else x
    ny = len(y)
    if trend > 0:
        ys = float(np.max(np.abs(y)))
        if ys == 0.0 or not math.isfinite(ys):
            return None
        y = y / ys
    p = order
    # y[k] = sum_i a_i y[k-i], all channels share a
    rows = [np.column_stack([y[p - i - 1:ny - i - 1, c] for i in range(p)]) for c in range(m)]
    Y = np.concatenate([y[p:, c] for c in range(m)])
    X = np.vstack(rows)
    a, *_ = np.linalg.lstsq(X, Y, rcond=None)
    z = np.roots(np.concatenate([[1.0], -a]))
    z = z[np.abs(z) > 1e-8]
    if len(z) == 0:
        return None
    k = np.arange(n)
    with np.errstate(over="ignore", invalid="ignore"):
        V = np.power.outer(z, k).T                      # (n, modes)
    if not np.all(np.isfinite(V)):
        return None
    if trend > 0:
        u = (k - 0.5 * (n - 1)) / max(0.5 * (n - 1), 1.0)
        P = np.column_stack([u ** i for i in range(trend + 1)]).astype(complex)
        coef, *_ = np.linalg.lstsq(np.hstack([V, P]), x.astype(complex), rcond=None)
        B = coef[:len(z)]
        fit = (np.hstack([V, P]) @ coef).real
    else:
        B, *_ = np.linalg.lstsq(V, x.astype(complex), rcond=None)   # (modes, m)
        fit = (V @ B).real
    resid = float(np.sqrt(np.mean((fit - x) ** 2)) / max(np.sqrt(np.mean(x ** 2)), 1e-300))
    end_amp = np.sqrt(np.sum(np.abs(B * (z[:, None] ** (n - 1))) ** 2, axis=1) / m)
    # a complex pair contributes twice; their amplitudes are equal, so argmax is fine
    i = int(np.argmax(end_amp))
    lam = np.log(z[i]) / h
    return ModeEstimate(growth_rate_per_s=float(lam.real),
                        frequency_hz=float(abs(lam.imag) / (2 * math.pi)),
                        amplitude=float(end_amp[i] * scale * (2 if abs(lam.imag) > 0 else 1)),
                        fit_residual=resid)


@dataclass(frozen=True)
class Verdict:
    """What the gap signals say.

    verdict : stable | dynamic_instability | static_instability | magnet_lock
    growth_rate_per_s, frequency_hz : of the dominant mode in the judged window
    onset_time_s : first time a magnet was at the stop (magnet lock), else None
    locked_magnets : names of magnets at the stop (any verdict)
    contact_time_s : first time a magnet was at the stop (any verdict), else None
    """

    verdict: str
    growth_rate_per_s: float | None
    frequency_hz: float | None
    onset_time_s: float | None = None
    locked_magnets: tuple = ()
    window_s: tuple | None = None
    contact_time_s: float | None = None
    #: a sustained oscillation larger than LIMIT_CYCLE_FRACTION of the gap (a dynamic
    #: instability judged by its amplitude), and that amplitude (m) at the window's end
    limit_cycle: bool = False
    amplitude_m: float | None = None

    def to_dict(self) -> dict:
        return {"verdict": self.verdict, "growth_rate_per_s": self.growth_rate_per_s,
                "frequency_hz": self.frequency_hz, "onset_time_s": self.onset_time_s,
                "locked_magnets": list(self.locked_magnets),
                "window_s": None if self.window_s is None else list(self.window_s),
                "contact_time_s": self.contact_time_s, "limit_cycle": self.limit_cycle,
                "amplitude_m": self.amplitude_m}


def _polyfit_channels(t, w, order):
    """Least-squares polynomial of ``order`` in t fitted to each column of w, evaluated at t."""
    u = (t - t.mean()) / max(float(np.ptp(t)), 1e-12)
    P = np.column_stack([u ** i for i in range(order + 1)])
    c, *_ = np.linalg.lstsq(P, w, rcond=None)
    return P @ c


def classify(growth_rate: float, frequency_hz: float, growth_tol: float = GROWTH_TOL,
             static_frequency_hz: float = STATIC_FREQUENCY_HZ) -> str:
    if growth_rate <= growth_tol:
        return STABLE
    return DYNAMIC if frequency_hz >= static_frequency_hz else STATIC


def judge(t, gaps, nominal_gap: float, names=None, stop_gap: float = 0.0,
          stop_tol: float = STOP_TOLERANCE_M, window_s: float | None = None, skip_s: float = 2.0,
          growth_tol: float = GROWTH_TOL,
          static_frequency_hz: float = STATIC_FREQUENCY_HZ,
          min_amplitude_m: float = 0.0, trend: int = 0) -> Verdict:
    """Verdict on a record of gaps (n samples x 16) sampled at times ``t`` (s).

    The dominant mode is fitted over the last ``window_s`` seconds (default:
    everything after the first ``skip_s`` seconds, where faster modes of the
    initial disturbance have died out). With ``min_amplitude_m`` a growing mode
    counts only once the gap deviation at the end of the window exceeds it and
    is larger than at the start of the window. With ``trend`` = p (a speed profile, see
    :func:`trend_order`) a polynomial drift of order p is no failure: the modes are fitted
    beside it and the growth test applies to what is left once it is removed.
    """
    t = np.asarray(t, dtype=float)
    g = np.asarray(gaps, dtype=float)
    names = tuple(names) if names is not None else tuple(f"m{i + 1}" for i in range(g.shape[1]))
    at_stop = g <= stop_gap + stop_tol
    if at_stop.any():
        first = int(np.argmax(at_stop.any(axis=1)))
        locked = tuple(n for n, hit in zip(names, at_stop.any(axis=0)) if hit)
        t_hit = float(t[first])
        # the approach: the last few seconds before the first contact
        sel = (t >= t_hit - (window_s or 4.0)) & (t <= t_hit)
        est = dominant_mode(t[sel], g[sel] - nominal_gap) if sel.sum() > 10 else None
        # a magnet at the stop is magnet lock whatever led there: near F_m0 = 0 the loop
        # loses its authority and the approach may oscillate (growth and frequency of the
        # approach are reported; the model tells the two apart, the gaps cannot reliably)
        return Verdict(MAGNET_LOCK, None if est is None else est.growth_rate_per_s,
                       None if est is None else est.frequency_hz, t_hit, locked,
                       None if est is None else (float(t[sel][0]), t_hit), t_hit)
    if len(t) < 2:
        return Verdict(STABLE, None, None)
    start = t[-1] - window_s if window_s else min(t[0] + skip_s, t[0] + 0.5 * (t[-1] - t[0]))
    sel = t >= start
    est = dominant_mode(t[sel], g[sel] - nominal_gap, trend=trend)
    if est is None:
        return Verdict(STABLE, None, None, window_s=(float(t[sel][0]), float(t[-1])))
    v = classify(est.growth_rate_per_s, est.frequency_hz, growth_tol, static_frequency_hz)
    w = g[sel] - nominal_gap
    if trend > 0:
        w = w - _polyfit_channels(t[sel], w, trend)
    n8 = max(len(w) // 8, 1)
    if v != STABLE and min_amplitude_m > 0:
        head, tail = float(np.max(np.abs(w[:n8]))), float(np.max(np.abs(w[-n8:])))
        # a growing fit counts only if the trace really grew over the window and is no
        # longer negligible (on a speed ramp a decaying transient can fit as growth)
        if tail < min_amplitude_m or tail < 1.05 * head:
            v = STABLE
    # a cycle is judged by its amplitude as well: sustained and large is a dynamic instability
    ts = t[sel]
    dt = float(np.median(np.diff(ts))) if len(ts) > 1 else 1.0
    seg = max(n8, int(math.ceil(1.5 / max(est.frequency_hz, static_frequency_hz) / dt)))
    amp_tail = float(np.max(np.ptp(w[-seg:], axis=0))) / 2
    cycle = False
    if 2 * seg <= len(w) and est.frequency_hz >= static_frequency_hz \
            and amp_tail >= LIMIT_CYCLE_FRACTION * nominal_gap:
        # the amplitude of consecutive segments back from the end: a cycle holds its largest
        # amplitude (a ring after a pulse decays from it, at its own rate)
        n_seg = len(w) // seg
        amps = [float(np.max(np.ptp(w[len(w) - (i + 1) * seg:len(w) - i * seg], axis=0))) / 2
                for i in range(n_seg)]                  # amps[0]: the last segment
        i_max = int(np.argmax(amps))
        cycle = i_max == 0 or math.log(amp_tail / amps[i_max]) / (i_max * seg * dt) >= -LIMIT_CYCLE_DECAY
    if cycle:
        v = DYNAMIC
    return Verdict(v, est.growth_rate_per_s, est.frequency_hz,
                   window_s=(float(t[sel][0]), float(t[-1])), limit_cycle=bool(cycle),
                   amplitude_m=amp_tail)


def judge_record(t, gaps, nominal_gap: float, speed_varies: bool, names=None,
                 stop_gap: float = 0.0, window_s: float | None = None) -> Verdict:
    """The verdict on a whole record, by the one rule of ``maglev run``, ``maglev analyze`` and
    the monitor: the judged window of :func:`judged_window_s` (unless ``window_s`` is given),
    a growing mode counts once it exceeds :data:`MIN_AMPLITUDE_M` and has grown over the
    window, and on a speed profile the load-following drift (:func:`trend_order`) is no
    failure."""
    t = np.asarray(t, dtype=float)
    if window_s is None and len(t) > 1:
        window_s = judged_window_s(float(t[-1] - t[0]), speed_varies)
    return judge(t, gaps, nominal_gap, names=names, stop_gap=stop_gap, window_s=window_s,
                 min_amplitude_m=MIN_AMPLITUDE_M, trend=trend_order(speed_varies))
