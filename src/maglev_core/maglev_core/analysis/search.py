"""Eigen-analysis of the closed loop and the critical-speed search.

The vehicle's linearisation depends on speed only through the dynamic
pressure q = rho v^2 / 2 times (C_L, C_theta) (ERRATA.md), so along one load
direction there is one critical *load*; the critical speed for any scale of
the coefficients follows from it (v proportional to 1/sqrt(C)).
:class:`CriticalSpeedSolver` caches the critical load per direction, which is
what makes a whole table of critical speeds cheap.

Failure modes (paper Section 5):

``dynamic_instability``
    a complex pair crosses into the right half-plane (unit circle, sampled);
``static_instability``
    a real eigenvalue crosses zero (z = 1, sampled);
``magnet_lock``
    Eq. (14) is violated first: some equilibrium magnet force F_m0,jk <= 0.
    Decided from the force itself, never from the eigenvalues.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maglev_core import model
from maglev_core.model import KMH, Gains, LoopGains
from maglev_core.model.params import VehicleParams
from maglev_core.modes import DYNAMIC, MAGNET_LOCK, STABLE, STATIC

from maglev_core.analysis import batch
from maglev_core.analysis.bracket import brent, refine_bumps
from maglev_core.analysis.eigen import (DEFAULT_MAX_SPEED_KMH, CriticalEigenvalue,
                                      check_delay, classify_eigenvalue,
                                      crossing_mode, loop_eigenvalues)


# --------------------------------------------------------------------------
# critical speed
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class CriticalSpeed:
    """Result of a critical-speed search.

    Attributes
    ----------
    critical_speed_kmh : speed of the first failure, or None if the loop stays
        stable up to ``max_speed_kmh``
    mode : ``dynamic_instability``, ``static_instability``, ``magnet_lock`` or
        ``stable``
    criterion : which test ended the search, in words
    eigenvalue : the crossing eigenvalue (s-plane), None for magnet lock
    magnet_lock_speed_kmh : where Eq. (14) would fail (None if never)
    locked_magnet : ``f{j}m{k}`` of the first magnet to lose its load
    delay_samples : computation delay of the sampled loop, control periods
    """

    cl: float
    cth: float
    gains: object
    control_rate_hz: float | None
    critical_speed_kmh: float | None
    mode: str
    criterion: str
    eigenvalue: CriticalEigenvalue | None
    magnet_lock_speed_kmh: float | None
    locked_magnet: str | None
    max_speed_kmh: float
    delay_samples: int = 0
    #: the magnets out (``f{j}m{k}``), their load shared by the reported rule
    #: (:mod:`maglev_core.model.degraded`); empty for the healthy vehicle
    magnets_out: tuple = ()

    @property
    def critical_speed_mps(self):
        return None if self.critical_speed_kmh is None else self.critical_speed_kmh * KMH

    def to_dict(self) -> dict:
        return {
            "cl": self.cl, "cth": self.cth,
            **_gains_fields(self.gains),
            "control_rate_hz": self.control_rate_hz,
            "delay_samples": self.delay_samples,
            "critical_speed_kmh": self.critical_speed_kmh,
            "mode": self.mode,
            "criterion": self.criterion,
            "eigenvalue": None if self.eigenvalue is None else self.eigenvalue.to_dict(),
            "magnet_lock_speed_kmh": self.magnet_lock_speed_kmh,
            "locked_magnet": self.locked_magnet,
            "max_speed_kmh": self.max_speed_kmh,
            "magnets_out": list(self.magnets_out),
        }


def _gains_fields(gains) -> dict:
    """kp, kd, ki of uniform gains; with per-frame gains kp, kd, ki are None and
    ``frame_gains`` (or ``magnet_gains``) holds them."""
    d = model.gains_to_dict(gains)
    if "kp" in d:
        return d
    return {"kp": None, "kd": None, "ki": None, **d}


@dataclass(frozen=True)
class _DirectionResult:
    """Critical load Q* = q* |c| along one unit load direction."""

    Q: float | None          # None: stable up to Q_top
    Q_top: float
    mode: str
    eigenvalue: CriticalEigenvalue | None
    criterion: str



#: entries a solver keeps per cache (critical loads, loop builders, load slopes)
CACHE_SIZE = 256


class _LRU(dict):
    """A dict that forgets its least recently used entries beyond ``size``."""

    def __init__(self, size):
        super().__init__()
        self.size = int(size)

    def get(self, key, default=None):
        if key in self:
            v = super().pop(key)
            super().__setitem__(key, v)      # most recent last
            return v
        return default

    def __setitem__(self, key, value):
        if key in self:
            super().pop(key)
        super().__setitem__(key, value)
        while len(self) > self.size:
            super().pop(next(iter(self)))


class CriticalSpeedSolver:
    """Critical speeds for one vehicle, cached per load direction and gains.

    Parameters
    ----------
    params : VehicleParams
    grid : number of speed samples used to bracket the first crossing
    rtol : relative tolerance on the critical speed
    max_speed_kmh : top of the search when no magnet can lock
    magnets_out : the degraded vehicle's open coils (0-based indices or ``f{j}m{k}`` names):
        their frames' loads shared by the reported rule of :mod:`maglev_core.model.degraded`,
        every gap at delta0, so the equilibrium forces stay linear in the dynamic pressure,
        F = P (W - q a), and the one search serves it
    """

    def __init__(self, params: VehicleParams, grid: int = 10, rtol: float = 1e-6,
                 max_speed_kmh: float = DEFAULT_MAX_SPEED_KMH, magnets_out=()):
        if grid < 2:
            raise ValueError("grid must be at least 2")
        self.params = params
        self.grid = int(grid)
        self.rtol = float(rtol)
        self.max_speed_kmh = float(max_speed_kmh)
        # bounded: a monitor that lives for days sees gains set at run time and many loads
        self._cache = _LRU(CACHE_SIZE)
        self._builders = _LRU(CACHE_SIZE)
        self._W = params.static_magnet_load
        self._slopes = _LRU(CACHE_SIZE)
        from maglev_core.model import degraded
        out = degraded.parse_magnets_out(params, [m if isinstance(m, str) else
                                                  degraded.magnet_names_of(params, [m])[0] for m in magnets_out])
        self.magnets_out = tuple(degraded.magnet_names_of(params, out))
        self._P = None
        if out:
            self._P = degraded.sharing_matrix(params, out)
            self._W = (self._P @ np.full(params.n_magnets, params.static_magnet_load)).reshape(
                params.n_frames, params.n_magnets_per_frame)
        #: the magnets that carry load (all but the open coils)
        self._live = np.ones((params.n_frames, params.n_magnets_per_frame), dtype=bool)
        for n in out:
            self._live.flat[n] = False

    # -- one evaluation ---------------------------------------------------
    def _slope(self, ul, ut):
        a = self._slopes.get((ul, ut))
        if a is None:
            a = model.magnet_load_slope(self.params, ul, ut)
            if self._P is not None:
                a = (self._P @ a.reshape(-1)).reshape(a.shape)
            self._slopes[(ul, ut)] = a
        return a

    def _lock(self, ul, ut):
        """``(Q_lock, (j, k))``: the smallest load along (ul, ut) at which a magnet that carries
        load reaches F_m0 = 0 (Eq. 14), or ``(inf, None)``."""
        a = self._slope(ul, ut)
        W = np.broadcast_to(self._W, a.shape)
        with np.errstate(divide="ignore", invalid="ignore"):
            Q = np.where(self._live & (a > 0.0), W / np.where(a > 0.0, a, 1.0), np.inf)
        n = int(np.argmin(Q))
        if not math.isfinite(float(Q.flat[n])):
            return math.inf, None
        j, k = np.unravel_index(n, a.shape)
        return float(Q.flat[n]), (int(j) + 1, int(k) + 1)

    def _k(self, Q, ul, ut):
        return model.linearisation_constants(self.params, self._W - Q * self._slope(ul, ut))

    def _builder(self, gains):
        b = self._builders.get(gains)
        if b is None:
            b = self._builders[gains] = model.ReducedLoop(self.params, gains)
        return b

    def _eigs(self, Q, ul, ut, gains, T, d=0):
        k_i, k_c = self._k(Q, ul, ut)
        builder = self._builder(gains) if T is None else None
        return loop_eigenvalues(self.params, k_i, k_c, gains, T, d, builder)

    def _continue_to_pd(self, Q, ul, ut, gains, T, lam, d=0):
        """Classify a PID crossing by the PD mode it continues to as k_i -> 0
        (:func:`crossing_mode`)."""
        k_i, k_c = self._k(Q, ul, ut)
        return crossing_mode(self.params, k_i, k_c, gains, T, d, lam)

    # -- along one direction ----------------------------------------------
    def _search(self, ul, ut, gains, T, Q_cap, d=0):
        Q_lock = self._lock(ul, ut)[0]
        Q_top = min(Q_lock * (1.0 - 1e-12), Q_cap)

        def f(sqrtQ):
            return float(np.max(self._eigs(sqrtQ * sqrtQ, ul, ut, gains, T, d)[0].real))

        r_top = math.sqrt(Q_top)
        prev_r, prev_f = 0.0, f(0.0)
        if prev_f >= 0.0:
            lam, z = self._eigs(0.0, ul, ut, gains, T, d)
            i = int(np.argmax(lam.real))
            ev = CriticalEigenvalue(complex(lam[i]), None if z is None else complex(z[i]))
            return _DirectionResult(0.0, Q_top, classify_eigenvalue(ev.value), ev,
                                    "unstable at rest: an eigenvalue is already in the "
                                    "right half-plane at zero speed")
        rs, fs = [0.0], [prev_f]
        bracket = None
        for n in range(1, self.grid + 1):
            r = r_top * n / self.grid
            fr = f(r)
            if fr >= 0.0:
                bracket = (prev_r, r, prev_f, fr)
                break
            rs.append(r)
            fs.append(fr)
            prev_r, prev_f = r, fr
        if bracket is None:
            bracket = refine_bumps(f, rs, fs)
        if bracket is not None:
            a, b, fa, fb = bracket
            root = brent(f, a, b, fa, fb, self.rtol * b)
            # report the crossing pair at the root
            lam, z = self._eigs(root * root, ul, ut, gains, T, d)
            i = int(np.argmax(lam.real))
            ev = CriticalEigenvalue(complex(lam[i]), None if z is None else complex(z[i]))
            mode = crossing = classify_eigenvalue(ev.value)
            note = ""
            if gains.has_integral and mode == DYNAMIC:
                mode = self._continue_to_pd(root * root, ul, ut, gains, T, ev.value, d)
                if mode == STATIC:
                    note = ("; continued to k_i = 0 it is the real (static) mode: the slow "
                            "oscillation comes from the integral term (paper Fig. 10b)")
            if T is None:
                crit = ("complex eigenvalue pair crossed the imaginary axis" if crossing == DYNAMIC
                        else "real eigenvalue crossed zero")
            else:
                crit = ("complex eigenvalue pair of the sampled loop crossed the unit circle"
                        if crossing == DYNAMIC else
                        "real eigenvalue of the sampled loop crossed z = 1")
            return _DirectionResult(root * root, Q_top, mode, ev, crit + note)
        if Q_top < Q_cap:
            return _DirectionResult(Q_lock, Q_top, MAGNET_LOCK, None,
                                    "equilibrium magnet force F_m0 reached 0 (Eq. 14)")
        return _DirectionResult(None, Q_top, STABLE, None,
                                "no eigenvalue crossed and no magnet lost its load "
                                "up to the maximum speed")

    def critical_speed(self, cl: float, cth: float, gains,
                       control_rate_hz: float | None = None,
                       delay_samples: int = 0) -> CriticalSpeed:
        """Critical speed for coefficients (C_L, C_theta), gains and control rate.

        ``control_rate_hz`` None or 0 means continuous control (the paper's
        loop); otherwise the sampled-data loop with zero-order hold at that rate.
        """
        for name, v in (("cl", cl), ("cth", cth)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        if control_rate_hz is not None and control_rate_hz != 0:
            if not math.isfinite(control_rate_hz) or control_rate_hz <= 0:
                raise ValueError(f"control rate must be positive (Hz), got {control_rate_hz!r}")
        T = 1.0 / control_rate_hz if control_rate_hz else None
        dly = check_delay(delay_samples, T)
        gains = model.simplify_gains(gains)
        p = self.params
        s = math.hypot(cl, cth)
        q_max = model.dynamic_pressure(p, self.max_speed_kmh * KMH)
        if s == 0.0:
            # no load: speed does not matter
            d = self._search(0.0, 0.0, gains, T, 0.0, dly)
            mode = d.mode if d.Q == 0.0 else STABLE
            return CriticalSpeed(cl, cth, gains, control_rate_hz or None,
                                 0.0 if d.Q == 0.0 else None, mode, d.criterion,
                                 d.eigenvalue, None, None, self.max_speed_kmh, dly, self.magnets_out)
        ul, ut = cl / s, cth / s
        Q_cap = q_max * s
        key = (round(ul, 12), round(ut, 12), gains, T, dly)
        d = self._cache.get(key)
        if d is None or not (d.Q is not None and d.Q <= Q_cap or d.Q is None and d.Q_top >= Q_cap):
            d = self._search(ul, ut, gains, T, Q_cap, dly)
            self._cache[key] = d
        Q_lock, mag = self._lock(ul, ut)
        v_lock = None if math.isinf(Q_lock) else model.speed_from_dynamic_pressure(p, Q_lock / s) / KMH
        locked = None if mag is None else f"f{mag[0]}m{mag[1]}"
        if d.Q is None or d.Q > Q_cap:
            return CriticalSpeed(cl, cth, gains, control_rate_hz or None, None, STABLE,
                                 "no eigenvalue crossed and no magnet lost its load up to "
                                 f"{self.max_speed_kmh:g} km/h", None, v_lock, locked,
                                 self.max_speed_kmh, dly, self.magnets_out)
        v = model.speed_from_dynamic_pressure(p, d.Q / s) / KMH
        crit = d.criterion
        if d.mode == MAGNET_LOCK:
            crit = f"equilibrium magnet force F_m0 of {locked} reached 0 (Eq. 14)"
        return CriticalSpeed(cl, cth, gains, control_rate_hz or None, v, d.mode, crit,
                             d.eigenvalue, v_lock, locked, self.max_speed_kmh, dly, self.magnets_out)


def critical_speed(params: VehicleParams, cl: float, cth: float, gains,
                   control_rate_hz: float | None = None, delay_samples: int = 0,
                   **solver_options) -> CriticalSpeed:
    """Critical speed of one configuration (see :class:`CriticalSpeedSolver`)."""
    return CriticalSpeedSolver(params, **solver_options).critical_speed(
        cl, cth, gains, control_rate_hz, delay_samples)


# --------------------------------------------------------------------------
# a batch of points
# --------------------------------------------------------------------------
def point_gains(point, frame_gains):
    if frame_gains is not None:
        return model.simplify_gains(LoopGains.per_frame([Gains(*g) for g in frame_gains]))
    return Gains(point["kp"], point["kd"], point["ki"])


def critical_speeds(params: VehicleParams, points, frame_gains=None,
                 max_speed_kmh=DEFAULT_MAX_SPEED_KMH, fast=True, stats=None) -> batch.BatchResult:
    """Critical speed of each point (dicts with kp, kd, ki, cl, cth, control_rate, delay_samples).

    Points with uniform gains and no delay go through the batched search (grouped by
    control rate, in the given order so neighbours seed each other); the others, or all
    with ``fast=False``, through the per-point :class:`CriticalSpeedSolver`: the one search serves a point and a batch.
    """
    points = list(points)
    n = len(points)
    out = batch.BatchResult.empty(n)
    gains = [point_gains(p, frame_gains) for p in points]
    use_fast = [fast and batch.fast_path_applies(g, p["delay_samples"])
                for g, p in zip(gains, points)]
    groups = {}
    for i, (p, f) in enumerate(zip(points, use_fast)):
        if f:
            groups.setdefault((p["control_rate"], p["ki"] != 0.0), []).append(i)
    for (rate, _pid), idx in groups.items():
        idx = np.array(idx)
        arr = lambda k: np.array([points[i][k] for i in idx], dtype=float)  # noqa: E731
        res = batch.solve_batch(params, arr("cl"), arr("cth"), arr("kp"), arr("kd"), arr("ki"),
                                    rate, max_speed_kmh=max_speed_kmh,
                                    seed_order=np.arange(len(idx)), stats=stats)
        out.put(idx, res)
    slow = [i for i, f in enumerate(use_fast) if not f]
    if slow:
        solver = CriticalSpeedSolver(params, max_speed_kmh=max_speed_kmh)
        res = []
        for i in slow:
            p = points[i]
            g = gains[i]
            if not isinstance(g, Gains) or p["delay_samples"]:
                r = solver.critical_speed(p["cl"], p["cth"], g, p["control_rate"],
                                          delay_samples=p["delay_samples"])
            else:
                r = solver.critical_speed(p["cl"], p["cth"], g, p["control_rate"])
            res.append(r)
        out.put(np.array(slow), batch.result_from_critical(res))
    return out
