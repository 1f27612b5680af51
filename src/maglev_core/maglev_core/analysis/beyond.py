"""Past the boundary: what the nonlinear vehicle does near and beyond its critical speed.

For a speed and an initial disturbance (a heave of frame 1, as a scenario's ``disturbance``) the
core's nonlinear plant closed by the frame laws at the control rate (the loop the ROS nodes close,
:class:`maglev_core.analysis.event.ClosedLoop`; many points at once in a
:class:`maglev_core.analysis.batch_loop.BatchLoop`, the same arithmetic row by row) runs until its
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
    growth rate is at least 4 times that, and it oscillates (at :data:`DRIFT_FREQUENCY_HZ` or
    faster: the steady spread of a slow drift is no cycle); with its amplitude and frequency;
``decays``
    the amplitude falls, and has fallen below :data:`DECAYED_FRACTION` of its largest, or falls
    at the linear loop's own decay rate (within :data:`RATE_MATCH`) while smaller than the
    disturbance: the response is back in the linear regime, where it decays.

A run that settles on none of these within ``max_s`` says so (``settled`` false) with what it
was doing: where the loop is linearly unstable, ``drifts`` when the motion is slower than
:data:`DRIFT_FREQUENCY_HZ`, else ``limit_cycle``; where it is stable, ``decays`` when the amplitude
fell over the last seconds, else ``limit_cycle``. Choices a dynamics engineer would defend, written in docs/beyond.md.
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
#: the continuous loop (no control rate) is integrated with RK4 steps of this length (s; the
#: outcome and rates near v* agree with 1e-4 s steps to 4 digits) ...
CONTINUOUS_STEP_S = 2.5e-4
#: ... and every loop's gaps are judged at this period (s; every step at 1 kHz and slower)
RECORD_PERIOD_S = 1.0e-3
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
    #: the amplitude's measured rate of change over the last JUDGE_S seconds (1/s; a log-linear
    #: fit of the chunk amplitudes), None when the run ended sooner
    amplitude_rate_per_s: float | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def _amplitude(dev) -> float:
    return float(np.max(np.ptp(dev, axis=0))) / 2


def _frequency(t, dev) -> float | None:
    from maglev_core.analysis.observe import dominant_mode
    est = dominant_mode(t, dev)
    return None if est is None else est.frequency_hz


def linear_mode(params: VehicleParams, speed_kmh, cl, cth, gains, control_rate_hz, delay_samples=0):
    """(growth rate 1/s, frequency Hz) of the loop's least stable eigenvalue there (the sampled
    loop's; ``control_rate_hz`` None: the continuous loop's)."""
    from maglev_core.analysis.eigen import loop_eigenvalues
    eq = model.equilibrium(params, model.aero_load(params, speed_kmh * model.KMH, cl, cth))
    if eq.locked:
        j, k = eq.weakest_magnet
        raise MaglevError(f"magnet f{j}m{k} has no equilibrium force at {speed_kmh:g} km/h (Eq. 14): "
                          "magnet lock, no loop to disturb")
    lam, _ = loop_eigenvalues(params, eq.k_i, eq.k_c, gains,
                              None if control_rate_hz is None else 1.0 / control_rate_hz, delay_samples)
    lead = lam[int(np.argmax(lam.real))]
    return float(lead.real), float(abs(lead.imag) / (2 * math.pi))


def outcome(params: VehicleParams, speed_kmh: float, cl: float, cth: float, gains,
            control_rate_hz: float | None, disturbance_m: float = 1e-4, delay_samples: int = 0,
            max_s: float = MAX_S) -> Outcome:
    """The settled outcome of the nonlinear loop at one point (module docstring)."""
    return outcomes(params, [OutcomePoint(speed_kmh, cl, cth, gains, disturbance_m)], control_rate_hz,
                    delay_samples, max_s)[0]


@dataclass(frozen=True)
class OutcomePoint:
    """One run of :func:`outcomes`: speed (km/h), load coefficients, uniform gains, heave (m)."""
    speed_kmh: float
    cl: float
    cth: float
    gains: object
    disturbance_m: float = 1e-4


class _Judge:
    """The outcome of one row from its gaps, chunk by chunk (module docstring)."""

    def __init__(self, params, point, sigma, f_lin, judge_n):
        self.names = params.magnet_names()
        self.d0 = params.delta0
        self.sigma, self.judge_n = sigma, judge_n
        self.dist = float(point.disturbance_m)
        self.amps, self.chunks = [], []
        self.base = dict(speed_kmh=float(point.speed_kmh), disturbance_mm=1e3 * self.dist,
                         linear_growth_rate_per_s=sigma, linear_frequency_hz=f_lin)

    def _recent(self, chunks_t, tail_t=None, tail=None):
        tt = list(chunks_t[-len(self.chunks):]) if self.chunks else []
        dd = list(self.chunks)
        if tail is not None:
            tt.append(tail_t)
            dd.append(tail)
        if not tt:
            return np.zeros(0), np.zeros((0, len(self.names)))
        return np.concatenate(tt), np.concatenate(dd)

    def at_stop(self, t, g, chunks_t, tail_t, tail) -> Outcome:
        tt, dd = self._recent(chunks_t, tail_t, tail)
        f = _frequency(tt, dd) if len(tt) > 40 else None
        kind = "drifts" if f is not None and f < DRIFT_FREQUENCY_HZ else "contact"
        return Outcome(outcome=kind, settled=True, sim_time_s=t, contact_time_s=t,
                       magnet=self.names[int(np.argmin(g))], frequency_hz=f, **self.base)

    def departed(self, t, g, chunks_t, tail_t, tail) -> Outcome:
        tt, dd = self._recent(chunks_t, tail_t, tail)
        f = _frequency(tt, dd) if len(tt) > 40 else None
        return Outcome(outcome="drifts", settled=True, sim_time_s=t, departure_time_s=t,
                       magnet=self.names[int(np.argmax(g))], frequency_hz=f, **self.base)

    def chunk(self, t, chunks_t, dev) -> Outcome | None:
        """A chunk of gap deviations ended at ``t``: the settled outcome, or None."""
        self.amps.append(_amplitude(dev))
        self.chunks.append(dev)
        del self.chunks[:-self.judge_n]
        verdict = _settled(self.amps, self.sigma, self.judge_n, CHUNK_S, self.dist)
        if verdict is None:
            return None
        tt, dd = self._recent(chunks_t)
        f = _frequency(tt, dd)
        if verdict == "limit_cycle" and (f is None or f < DRIFT_FREQUENCY_HZ):
            return None         # a steady spread of a slow drift is no cycle: the drift goes on
        return Outcome(outcome=verdict, settled=True, sim_time_s=t, amplitude_mm=1e3 * self.amps[-1],
                       frequency_hz=f, amplitude_rate_per_s=self._measured_rate(), **self.base)

    def _measured_rate(self):
        return _rate(self.amps, self.judge_n, CHUNK_S) if len(self.amps) >= self.judge_n else None

    def unsettled(self, t, chunks_t) -> Outcome:
        """The run ended unsettled: what it was doing."""
        rate = _rate(self.amps, self.judge_n, CHUNK_S)
        tt, dd = self._recent(chunks_t)
        f = _frequency(tt, dd) if len(tt) > 40 else None
        if self.sigma > 0:          # a linearly unstable loop does not decay to its equilibrium
            kind = "drifts" if f is not None and f < DRIFT_FREQUENCY_HZ else "limit_cycle"
        else:
            kind = "decays" if rate < 0 else "limit_cycle"
        return Outcome(outcome=kind, settled=False, sim_time_s=t,
                       amplitude_mm=1e3 * self.amps[-1] if self.amps else None, frequency_hz=f,
                       amplitude_rate_per_s=self._measured_rate(), **self.base)


def outcomes(params: VehicleParams, points, control_rate_hz: float | None, delay_samples: int = 0,
             max_s: float = MAX_S) -> list:
    """The settled outcome of the nonlinear loop at every :class:`OutcomePoint`, in order.

    The points run together, a row each, in one :class:`maglev_core.analysis.batch_loop.BatchLoop`
    (a row leaves the batch when its outcome is known); each row is judged alone, so a point's
    outcome does not depend on the others."""
    from maglev_core.analysis.batch_loop import BatchLoop
    from maglev_core.model import Gains
    points = list(points)
    if not points:
        return []
    for pt in points:
        if not isinstance(pt.gains, Gains):
            raise MaglevError("the nonlinear loop takes the paper's uniform gains (kp, kd[, ki])")
    continuous = control_rate_hz is None
    if continuous and delay_samples:
        raise MaglevError("a continuous loop has no computation delay: delay_samples must be 0")
    T = CONTINUOUS_STEP_S if continuous else 1.0 / control_rate_hz
    rec = max(1, int(round(RECORD_PERIOD_S / T)))      # steps per recorded sample
    per = max(1, int(round(CHUNK_S / (T * rec))))
    judge_n = max(2, int(round(JUDGE_S / CHUNK_S)))
    judges = []
    for pt in points:
        sigma, f_lin = linear_mode(params, pt.speed_kmh, pt.cl, pt.cth, pt.gains, control_rate_hz,
                                   delay_samples)
        judges.append(_Judge(params, pt, sigma, f_lin, judge_n))
    loop = BatchLoop(params, [pt.speed_kmh for pt in points], [pt.cl for pt in points],
                     [pt.cth for pt in points], [(pt.gains.kp, pt.gains.kd, pt.gains.ki) for pt in points],
                     T, delay_samples, [pt.disturbance_m for pt in points], continuous=continuous)
    d0 = params.delta0
    contact_gap = loop._pl.stop_gap + STOP_TOLERANCE_M
    out = [None] * len(points)
    chunks_t = []
    buf_t = np.empty(per)
    buf = np.empty((per, len(points), params.n_magnets))
    i = 0
    for k in range(int(round(max_s / T))):
        g = loop.gaps()
        now = k % rec == 0                  # a recorded sample (every step at 1 kHz and slower)
        if now:
            buf_t[i] = loop.t
            buf[i, :len(g)] = g - d0
        ended = (g.min(axis=1) <= contact_gap) | (g.max(axis=1) >= DEPARTED_GAPS * d0)
        if ended.any():
            n_tail = i + 1 if now else i
            for r in np.flatnonzero(ended):
                j = judges[loop.rows[r]]
                how = j.at_stop if g[r].min() <= contact_gap else j.departed
                out[loop.rows[r]] = how(loop.t, g[r], chunks_t, buf_t[:n_tail].copy(), buf[:n_tail, r].copy())
            keep = ~ended
            buf[:, :int(keep.sum())] = buf[:, :len(g)][:, keep]
            loop.keep(keep)
            if not len(loop.rows):
                return out
        if not now:
            loop.step()
            continue
        i += 1
        if i == per:
            i = 0
            chunks_t.append(buf_t.copy())
            del chunks_t[:-judge_n]
            done = np.zeros(len(loop.rows), dtype=bool)
            for r, row in enumerate(loop.rows):
                o = judges[row].chunk(loop.t, chunks_t, buf[:, r].copy())
                if o is not None:
                    out[row], done[r] = o, True
            if done.any():
                keep = ~done
                loop.keep(keep)
                if not len(loop.rows):
                    return out
        loop.step()
    for row in loop.rows:
        out[row] = judges[row].unsettled(loop.t, chunks_t)
    return out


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
    control_rate_hz: float | None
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
    within 30 %); ``undetermined`` otherwise (too few points past the boundary, or cycles that had
    not settled: only a settled cycle's amplitude counts)."""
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
    cycles = [p for p in first if p.outcome == "limit_cycle" and p.settled and p.amplitude_mm]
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


def beyond(params: VehicleParams, cl: float, cth: float, gains, control_rate_hz: float | None,
           speeds_kmh=None, around=None, disturbances_mm=(0.1,), delay_samples: int = 0,
           max_s: float = MAX_S) -> BeyondResult:
    """Outcomes at ``speeds_kmh`` (or at ``around`` x the loop's own critical speed) for each
    disturbance (mm), the bifurcation kind and the largest decaying disturbance below v*."""
    from maglev_core.analysis.search import CriticalSpeedSolver
    crit = CriticalSpeedSolver(params).critical_speed(cl, cth, gains, control_rate_hz, delay_samples)
    v_star = crit.critical_speed_kmh
    if speeds_kmh is None:
        if v_star is None:
            raise MaglevError("the loop has no critical speed here: give absolute speeds (--speeds)")
        speeds_kmh = [v_star * f for f in around]
    pts = outcomes(params, [OutcomePoint(v, cl, cth, gains, 1e-3 * dmm)
                            for v in speeds_kmh for dmm in disturbances_mm],
                   control_rate_hz, delay_samples, max_s)
    largest = {}
    for v in sorted({p.speed_kmh for p in pts if v_star is None or p.speed_kmh < v_star}):
        ok = [p.disturbance_mm for p in pts if p.speed_kmh == v and p.outcome == "decays"]
        largest[f"{v:.1f}"] = max(ok) if ok else None
    return BeyondResult(critical_speed_kmh=v_star, mode=crit.mode,
                        control_rate_hz=None if control_rate_hz is None else float(control_rate_hz),
                        points=tuple(pts), bifurcation=bifurcation_kind(pts, v_star, crit.mode),
                        largest_decaying_disturbance_mm=largest)


#: the monitor's table of what lies past the boundary: these fractions of the critical speed, ...
PAST_RATIOS = (1.05, 1.1, 1.2)
#: ... after this heave of frame 1 (mm), each run at most this long (s of sim time)
PAST_DISTURBANCE_MM = 0.1
PAST_MAX_S = MAX_S


def past_boundary(params: VehicleParams, cl: float, cth: float, gains, control_rate_hz: float,
                  delay_samples: int = 0, ratios=PAST_RATIOS, disturbance_mm: float = PAST_DISTURBANCE_MM,
                  max_s: float = PAST_MAX_S) -> dict:
    """The small table of what the nonlinear loop does just past its critical speed (what the
    monitor reports beside the predicted critical speed, computed once per loop): the critical
    speed and mode, the bifurcation kind, and per fraction of the critical speed its outcome
    (``speed_ratio``, ``speed_kmh``, ``outcome``, ``settled``, ``amplitude_mm``, ``frequency_hz``,
    ``contact_time_s``, ``departure_time_s``, ``magnet``). A loop with no positive critical speed
    has no table: ``{"critical_speed_kmh": ..., "mode": ..., "points": []}`` and why."""
    from maglev_core.analysis.search import CriticalSpeedSolver
    crit = CriticalSpeedSolver(params).critical_speed(cl, cth, gains, control_rate_hz, delay_samples)
    v = crit.critical_speed_kmh
    out = {"critical_speed_kmh": v, "mode": crit.mode, "disturbance_mm": float(disturbance_mm),
           "max_s": float(max_s), "points": []}
    if not v:
        out["why"] = ("stable up to the search's top speed" if v is None else "unstable at rest")
        out["bifurcation"] = None
        return out
    from maglev_core.modes import MAGNET_LOCK
    if crit.mode == MAGNET_LOCK:
        out["why"] = "past it a magnet has no equilibrium (Eq. 14): no loop to disturb"
        out["bifurcation"] = None
        return out
    pts = outcomes(params, [OutcomePoint(r * v, cl, cth, gains, 1e-3 * disturbance_mm) for r in ratios],
                   control_rate_hz, delay_samples, max_s)
    out["bifurcation"] = bifurcation_kind(pts, v, crit.mode)
    for r, p in zip(ratios, pts):
        out["points"].append({"speed_ratio": float(r), "speed_kmh": p.speed_kmh, "outcome": p.outcome,
                              "settled": p.settled, "amplitude_mm": p.amplitude_mm,
                              "frequency_hz": p.frequency_hz, "contact_time_s": p.contact_time_s,
                              "departure_time_s": p.departure_time_s, "magnet": p.magnet})
    return out
