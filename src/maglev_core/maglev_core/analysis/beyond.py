"""Past the boundary: what the nonlinear vehicle does near and beyond its critical speed.

For a speed and an initial disturbance (a heave of frame 1, as a scenario's ``disturbance``) the
core's nonlinear plant closed by the frame laws at the control rate
(:class:`maglev_core.analysis.event.ClosedLoop`, the loop the ROS nodes close) runs until its
outcome is settled:

``contact``
    a magnet reaches the stop (gap within the plant's 0.2 mm tolerance of it) while oscillating:
    the time and the magnet;
``drifts``
    the static instability: a non-oscillating departure (its dominant mode slower than 0.5 Hz),
    with the time of contact when it gets there within the run, or the time a magnet lost its
    hold (its gap beyond :data:`DEPARTED_GAPS` nominal gaps: the frame falls away from the rail);
``limit_cycle``
    the loop is linearly unstable there, but the oscillation has stopped growing: its amplitude
    (half the peak-to-peak, the largest magnet's) has changed by less than
    :data:`CYCLE_STEADY_PER_S` per second over the last :data:`JUDGE_S` seconds, while the linear
    growth rate is at least 4 times that; with its amplitude and frequency;
``decays``
    the amplitude falls, and has fallen below :data:`DECAYED_FRACTION` of its largest, or falls
    at the linear loop's own decay rate (within :data:`RATE_MATCH`) while smaller than the
    disturbance: the response is back in the linear regime, where it decays.

A run that settles on none of these within ``max_s`` says so (``settled`` false) with what it
was doing. Choices a dynamics engineer would defend, written in docs/beyond.md.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from maglev_core import model
from maglev_core.errors import MaglevError
from maglev_core.model.params import VehicleParams
from maglev_core.model.plant import STOP_TOLERANCE_M

OUTCOMES = ("decays", "limit_cycle", "contact", "drifts")
#: the amplitude is judged per chunk of this many seconds of sim time
CHUNK_S = 0.5
#: ... over the last JUDGE_S seconds
JUDGE_S = 4.0
#: a cycle's amplitude is steady when it changes by less than this per second (1/s)
CYCLE_STEADY_PER_S = 0.01
#: decayed: below this fraction of the largest amplitude of the run
DECAYED_FRACTION = 0.01
#: the measured decay rate matches the linear one within this fraction
RATE_MATCH = 0.3
#: the longest run (s of sim time) before an outcome is called unsettled
MAX_S = 120.0
#: oscillations slower than this are a drift (Hz; as analysis.observe)
DRIFT_FREQUENCY_HZ = 0.5
#: a gap beyond this many nominal gaps: the magnet has lost its hold (the force of Eq. 5 is a
#: ninth of the nominal one), and the run ends
DEPARTED_GAPS = 3.0


@dataclass(frozen=True)
class Outcome:
    """What the nonlinear loop does at one speed after one disturbance (SI, with mm and km/h)."""
    speed_kmh: float
    disturbance_mm: float
    outcome: str
    settled: bool
    sim_time_s: float
    linear_growth_rate_per_s: float
    linear_frequency_hz: float
    amplitude_mm: float | None = None
    frequency_hz: float | None = None
    contact_time_s: float | None = None
    magnet: str | None = None
    departure_time_s: float | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def _amplitude(dev) -> float:
    return float(np.max(np.ptp(dev, axis=0))) / 2


def _frequency(t, dev) -> float | None:
    from maglev_core.analysis.observe import dominant_mode
    est = dominant_mode(t, dev)
    return None if est is None else est.frequency_hz


def linear_mode(params: VehicleParams, speed_kmh, cl, cth, gains, control_rate_hz, delay_samples=0):
    """(growth rate 1/s, frequency Hz) of the sampled loop's least stable eigenvalue there."""
    from maglev_core.analysis.eigen import loop_eigenvalues
    eq = model.equilibrium(params, model.aero_load(params, speed_kmh * model.KMH, cl, cth))
    if eq.locked:
        j, k = eq.weakest_magnet
        raise MaglevError(f"magnet f{j}m{k} has no equilibrium force at {speed_kmh:g} km/h (Eq. 14): "
                          "magnet lock, no loop to disturb")
    lam, _ = loop_eigenvalues(params, eq.k_i, eq.k_c, gains, 1.0 / control_rate_hz, delay_samples)
    lead = lam[int(np.argmax(lam.real))]
    return float(lead.real), float(abs(lead.imag) / (2 * math.pi))


def outcome(params: VehicleParams, speed_kmh: float, cl: float, cth: float, gains,
            control_rate_hz: float, disturbance_m: float = 1e-4, delay_samples: int = 0,
            max_s: float = MAX_S, substeps: int = 1) -> Outcome:
    """The settled outcome of the nonlinear loop (module docstring)."""
    from maglev_core.analysis.event import ClosedLoop
    sigma, f_lin = linear_mode(params, speed_kmh, cl, cth, gains, control_rate_hz, delay_samples)
    T = 1.0 / control_rate_hz
    loop = ClosedLoop(params, speed_kmh, cl, cth, gains, T, delay_samples, substeps,
                      {"z_b1": float(disturbance_m)} if disturbance_m else None)
    names = params.magnet_names()
    per = max(1, int(round(CHUNK_S / T)))
    judge_n = max(2, int(round(JUDGE_S / CHUNK_S)))
    amps, chunks_t, chunks_d = [], [], []
    d0 = params.delta0
    base = dict(speed_kmh=float(speed_kmh), disturbance_mm=1e3 * float(disturbance_m),
                linear_growth_rate_per_s=sigma, linear_frequency_hz=f_lin)
    steps = int(round(max_s / T))
    buf_t = np.empty(per)
    buf = np.empty((per, params.n_magnets))
    i = 0
    for k in range(steps):
        g = loop.plant.gaps()
        buf_t[i], buf[i] = loop.t, g - d0
        if g.min() <= loop.plant.stop_gap + STOP_TOLERANCE_M:
            tt = np.concatenate(chunks_t[-judge_n:] + [buf_t[:i + 1]])
            dd = np.concatenate(chunks_d[-judge_n:] + [buf[:i + 1]])
            f = _frequency(tt, dd) if len(tt) > 40 else None
            kind = "drifts" if f is not None and f < DRIFT_FREQUENCY_HZ else "contact"
            return Outcome(outcome=kind, settled=True, sim_time_s=loop.t, contact_time_s=loop.t,
                           magnet=names[int(np.argmin(g))], frequency_hz=f, **base)
        if g.max() >= DEPARTED_GAPS * d0:
            tt = np.concatenate(chunks_t[-judge_n:] + [buf_t[:i + 1]])
            dd = np.concatenate(chunks_d[-judge_n:] + [buf[:i + 1]])
            f = _frequency(tt, dd) if len(tt) > 40 else None
            return Outcome(outcome="drifts", settled=True, sim_time_s=loop.t, departure_time_s=loop.t,
                           magnet=names[int(np.argmax(g))], frequency_hz=f, **base)
        i += 1
        if i == per:
            i = 0
            amps.append(_amplitude(buf))
            chunks_t.append(buf_t.copy())
            chunks_d.append(buf.copy())
            verdict = _settled(amps, sigma, judge_n, CHUNK_S, float(disturbance_m))
            if verdict is not None:
                tt, dd = np.concatenate(chunks_t[-judge_n:]), np.concatenate(chunks_d[-judge_n:])
                f = _frequency(tt, dd)
                return Outcome(outcome=verdict, settled=True, sim_time_s=loop.t,
                               amplitude_mm=1e3 * amps[-1], frequency_hz=f, **base)
        loop.advance(loop.voltages())
    # unsettled: say what it was doing
    rate = _rate(amps, judge_n, CHUNK_S)
    tt = np.concatenate(chunks_t[-judge_n:]) if chunks_t else np.zeros(0)
    dd = np.concatenate(chunks_d[-judge_n:]) if chunks_d else np.zeros((0, params.n_magnets))
    f = _frequency(tt, dd) if len(tt) > 40 else None
    kind = ("drifts" if f is not None and f < DRIFT_FREQUENCY_HZ and rate > 0
            else "decays" if rate < 0 else "limit_cycle")
    return Outcome(outcome=kind, settled=False, sim_time_s=loop.t,
                   amplitude_mm=1e3 * amps[-1] if amps else None, frequency_hz=f, **base)


def _rate(amps, n, chunk_s) -> float:
    """The amplitude's rate of change (1/s) over the last ``n`` chunks (log-linear fit)."""
    if len(amps) < n:
        return 0.0
    a = np.maximum(np.asarray(amps[-n:]), 1e-300)
    x = np.arange(n) * chunk_s
    return float(np.polyfit(x, np.log(a), 1)[0])


def _settled(amps, sigma, n, chunk_s, disturbance_m):
    """The settled outcome from the chunk amplitudes so far, or None."""
    if len(amps) < n + 1:               # the first chunk holds the fast modes of the start
        return None
    peak = max(amps[1:])
    if amps[-1] < DECAYED_FRACTION * peak:
        return "decays"
    r = _rate(amps, n, chunk_s)
    if sigma < 0 and r < 0 and abs(r - sigma) <= RATE_MATCH * abs(sigma) and amps[-1] <= max(disturbance_m, 1e-9):
        return "decays"                  # back in the linear regime, decaying at its rate
    if sigma > 4 * CYCLE_STEADY_PER_S and abs(r) < CYCLE_STEADY_PER_S:
        return "limit_cycle"             # unstable, yet no longer growing: saturated
    return None


@dataclass(frozen=True)
class BeyondResult:
    """Outcomes over speeds and disturbances, the loop's critical speed and mode, the kind of
    bifurcation and, below the critical speed, the largest disturbance that still decays."""
    critical_speed_kmh: float | None
    mode: str | None
    control_rate_hz: float
    points: tuple
    bifurcation: str
    largest_decaying_disturbance_mm: dict

    def to_dict(self) -> dict:
        return {"critical_speed_kmh": self.critical_speed_kmh, "mode": self.mode,
                "control_rate_hz": self.control_rate_hz, "bifurcation": self.bifurcation,
                "largest_decaying_disturbance_mm": self.largest_decaying_disturbance_mm,
                "points": [p.to_dict() for p in self.points]}

    def plot(self, ax=None, title=None):
        from maglev_core.plot.figures import plot_beyond
        return plot_beyond(self, ax=ax, title=title)


def bifurcation_kind(points, critical_speed_kmh, mode) -> str:
    """``static`` (the static mode: a drift, no cycle); ``subcritical`` when a disturbance below
    the critical speed already reaches contact or a cycle, or the first speed past it ends in
    contact or a cycle larger than a quarter of the gap; ``supercritical`` when the cycles just
    past it grow from small like sqrt(v - v*) (their squared amplitudes linear in the speed
    within 30 %); ``undetermined`` otherwise (too few points past the boundary)."""
    from maglev_core.modes import STATIC
    if mode == STATIC:
        return "static"
    if critical_speed_kmh is None:
        return "undetermined"
    below = [p for p in points if p.speed_kmh < critical_speed_kmh]
    if any(p.outcome in ("contact", "limit_cycle") and p.settled for p in below):
        return "subcritical"
    past = sorted((p for p in points if p.speed_kmh > critical_speed_kmh),
                  key=lambda p: (p.speed_kmh, p.disturbance_mm))
    if not past:
        return "undetermined"
    smallest = min(p.disturbance_mm for p in past)
    first = [p for p in past if p.disturbance_mm == smallest]
    if first[0].outcome == "contact":
        return "subcritical"
    cycles = [p for p in first if p.outcome == "limit_cycle" and p.amplitude_mm]
    if cycles and cycles[0].amplitude_mm > 2.5:       # a quarter of TR08's gap at once
        return "subcritical"
    if len(cycles) >= 2:
        a2 = np.array([p.amplitude_mm ** 2 for p in cycles[:3]])
        dv = np.array([p.speed_kmh - critical_speed_kmh for p in cycles[:3]])
        ratio = (a2 / dv) / (a2[0] / dv[0])
        if np.all(np.abs(ratio - 1) <= 0.3):
            return "supercritical"
        return "subcritical" if a2[0] / dv[0] > a2[-1] / dv[-1] * 1.3 else "undetermined"
    return "undetermined"


def beyond(params: VehicleParams, cl: float, cth: float, gains, control_rate_hz: float,
           speeds_kmh=None, around=None, disturbances_mm=(0.1,), delay_samples: int = 0,
           max_s: float = MAX_S, progress=None) -> BeyondResult:
    """Outcomes at ``speeds_kmh`` (or at ``around`` x the loop's own critical speed) for each
    disturbance (mm), the bifurcation kind and the largest decaying disturbance below v*."""
    from maglev_core.analysis.search import CriticalSpeedSolver
    crit = CriticalSpeedSolver(params).critical_speed(cl, cth, gains, control_rate_hz, delay_samples)
    v_star = crit.critical_speed_kmh
    if speeds_kmh is None:
        if v_star is None:
            raise MaglevError("the loop has no critical speed here: give absolute speeds (--speeds)")
        speeds_kmh = [v_star * f for f in around]
    pts = []
    total = len(speeds_kmh) * len(disturbances_mm)
    for v in speeds_kmh:
        for dmm in disturbances_mm:
            pts.append(outcome(params, v, cl, cth, gains, control_rate_hz, 1e-3 * dmm, delay_samples, max_s))
            if progress is not None:
                progress(len(pts), total)
    largest = {}
    for v in sorted({p.speed_kmh for p in pts if v_star is None or p.speed_kmh < v_star}):
        ok = [p.disturbance_mm for p in pts if p.speed_kmh == v and p.outcome == "decays"]
        largest[f"{v:.1f}"] = max(ok) if ok else None
    return BeyondResult(critical_speed_kmh=v_star, mode=crit.mode, control_rate_hz=float(control_rate_hz),
                        points=tuple(pts), bifurcation=bifurcation_kind(pts, v_star, crit.mode),
                        largest_decaying_disturbance_mm=largest)
