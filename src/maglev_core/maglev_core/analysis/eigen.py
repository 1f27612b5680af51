"""Eigen-analysis of the closed loop: continuous, sampled with zero-order hold, with
computation delay; the failure mode of a crossing eigenvalue (paper Section 5).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from maglev_core import model
from maglev_core.model import Gains, KMH
from maglev_core.model.params import VehicleParams
from maglev_core.model.statespace import sampled_loop, zoh
from maglev_core.modes import DYNAMIC, MAGNET_LOCK, STABLE, STATIC

#: An eigenvalue with |Im| below this (rad/s) counts as real.
REAL_TOL = 1e-6
#: Default top of the speed search when no magnet can lock, km/h.
DEFAULT_MAX_SPEED_KMH = 5000.0


def classify_eigenvalue(lam: complex) -> str:
    """``dynamic_instability`` for a complex (oscillating) mode, else ``static_instability``."""
    return DYNAMIC if abs(complex(lam).imag) > REAL_TOL * max(1.0, abs(lam)) else STATIC


@dataclass(frozen=True)
class CriticalEigenvalue:
    """The least stable eigenvalue of the closed loop.

    ``value`` is in the s-plane (rad/s); for sampled control it is the
    continuous equivalent log(z)/T of the discrete eigenvalue ``z``.
    """

    value: complex
    z: complex | None = None

    @property
    def growth_rate(self) -> float:
        """Re(lambda), 1/s (positive grows)."""
        return float(self.value.real)

    @property
    def frequency_hz(self) -> float:
        return abs(self.value.imag) / (2.0 * math.pi)

    @property
    def damping_ratio(self) -> float:
        mag = abs(self.value)
        return float(-self.value.real / mag) if mag > 0 else 0.0

    @property
    def is_oscillatory(self) -> bool:
        return classify_eigenvalue(self.value) == DYNAMIC

    def to_dict(self) -> dict:
        d = {"real": float(self.value.real), "imag": float(self.value.imag),
             "frequency_hz": self.frequency_hz, "damping_ratio": self.damping_ratio}
        if self.z is not None:
            d["z_abs"] = abs(self.z)
            d["z_angle_rad"] = float(np.angle(self.z))
        return d


# --------------------------------------------------------------------------
# closed-loop eigenvalues at one operating point
# --------------------------------------------------------------------------
def check_delay(delay_samples, control_period) -> int:
    """Validate a computation delay (whole control periods; needs sampled control)."""
    if isinstance(delay_samples, bool) or not isinstance(delay_samples, (int, np.integer)):
        if isinstance(delay_samples, float) and delay_samples == int(delay_samples):
            delay_samples = int(delay_samples)
        else:
            raise ValueError(f"delay_samples must be a whole number >= 0, got {delay_samples!r}")
    d = int(delay_samples)
    if d < 0:
        raise ValueError(f"delay_samples must be a whole number >= 0, got {delay_samples!r}")
    if d > 0 and control_period is None:
        raise ValueError("a computation delay (delay_samples > 0) needs sampled control: "
                         "give a control rate")
    return d


def reduced_discrete_closed_loop(params: VehicleParams, k_i, k_c, gains, T: float,
                                 delay_samples: int = 0):
    """Sampled-data closed loop (zero-order hold, optional computation delay).

    The voltage computed from the state at t_(k-d) is held over [t_k, t_k + T) (d =
    ``delay_samples``; d = 0 is the loop without computation delay). Integral action is the
    controller's own forward-Euler sum xi_{k+1} = xi_k + T s_k. Returns the transition
    matrix of the reduced state: 28 plant states, the integral states (8 for uniform PID),
    and 8 d computed-but-not-yet-applied inputs.
    """
    A, B, SH = model.reduced_open_loop(params, k_i, k_c)
    Phi, Gam = zoh(A, B, T)
    gains = model.simplify_gains(gains)
    d = int(delay_samples)
    if d == 0 and isinstance(gains, Gains):
        L0 = params.inductance
        Kv = np.zeros((8, A.shape[0]))
        Kv[:, 0:10] = gains.kp / L0 * SH
        Kv[:, 10:20] = gains.kd / L0 * SH
        Acl = Phi + Gam @ Kv
        if not gains.has_integral:
            return Acl
        n = A.shape[0]
        F = np.zeros((n + 8, n + 8))
        F[:n, :n] = Acl
        F[:n, n:] = Gam * (gains.ki / L0)
        F[n:, 0:10] = T * SH
        F[n:, n:] = np.eye(8)
        return F
    Kx, Kz, Zx = model.reduced_feedback(params, k_i, gains)
    return sampled_loop(Phi, Gam, Kx, Kz, Zx, T, d)


def loop_matrix(params: VehicleParams, k_i, k_c, gains, control_period=None, delay_samples=0,
                builder=None) -> np.ndarray:
    """The reduced closed loop at one operating point: the continuous matrix, or the sampled
    transition matrix at ``control_period`` with ``delay_samples`` of computation delay."""
    if control_period is None:
        if builder is None:
            builder = model.ReducedLoop(params, gains)
        return builder.matrix(k_i, k_c)
    return reduced_discrete_closed_loop(params, k_i, k_c, gains, float(control_period), delay_samples)


def loop_eigenvalues(params: VehicleParams, k_i, k_c, gains, control_period=None, delay_samples=0,
                     builder=None):
    """``(lam, z)``: s-plane eigenvalues (log(z)/T when sampled) and z (None if continuous)."""
    M = loop_matrix(params, k_i, k_c, gains, control_period, delay_samples, builder)
    if control_period is None:
        return np.linalg.eigvals(M), None
    z = np.linalg.eigvals(M)
    with np.errstate(divide="ignore"):
        return np.log(z.astype(complex)) / float(control_period), z


def _scaled_integral(gains, factor):
    g = model.simplify_gains(gains)
    if isinstance(g, Gains):
        return Gains(g.kp, g.kd, g.ki * factor)
    return g.scaled_integral(factor)


def crossing_mode(params: VehicleParams, k_i, k_c, gains, control_period, delay_samples,
                  lam: complex) -> str:
    """Failure mode of a crossing eigenvalue ``lam``, as the paper classifies it.

    A complex pair is a dynamic instability, a real eigenvalue a static one. With integral
    action the static (real) mode of the PD loop merges with an integrator pole into a slow
    complex pair (paper Fig. 10b: "this belongs to static instability"): the crossing pair is
    followed to k_i = 0 by shrinking k_i geometrically and matching nearest eigenvalues; the
    mode is static if it ends on the real axis. The stability monitor and the critical-speed
    search both classify through this function.
    """
    mode = classify_eigenvalue(lam)
    g = model.simplify_gains(gains)
    if not g.has_integral or mode != DYNAMIC:
        return mode
    target = complex(lam)
    for factor in (0.3, 0.1, 0.03, 0.01, 0.0):
        gf = _scaled_integral(g, factor)
        cand, _ = loop_eigenvalues(params, k_i, k_c, gf, control_period, delay_samples)
        if not gf.has_integral:
            cand = np.append(cand, 0.0)  # the integrator poles at k_i = 0
        target = complex(cand[int(np.argmin(np.abs(cand - target)))])
    return classify_eigenvalue(target)


@dataclass(frozen=True)
class EigenAnalysis:
    """Closed-loop eigenvalues at one operating point.

    Attributes
    ----------
    eigenvalues : s-plane eigenvalues (continuous equivalents log(z)/T when
        sampled), structural modes excluded
    z : discrete eigenvalues for sampled control, else None
    equilibrium : the equilibrium they belong to
    gains : :class:`Gains` or :class:`LoopGains`
    control_period : s, or None for continuous control
    delay_samples : computation delay in control periods (sampled control)
    """

    eigenvalues: np.ndarray
    z: np.ndarray | None
    equilibrium: model.Equilibrium
    gains: object
    control_period: float | None
    _matrix: np.ndarray = field(repr=False, compare=False, default=None)
    equilibrium_params: VehicleParams = field(repr=False, compare=False, default=None)
    delay_samples: int = 0

    @property
    def critical(self) -> CriticalEigenvalue:
        i = int(np.argmax(self.eigenvalues.real))
        return CriticalEigenvalue(complex(self.eigenvalues[i]),
                                  None if self.z is None else complex(self.z[i]))

    @property
    def largest_real_part(self) -> float:
        return float(np.max(self.eigenvalues.real))

    @property
    def stable(self) -> bool:
        return self.largest_real_part < 0.0 and not self.equilibrium.locked

    @property
    def failure_mode(self) -> str:
        """Which failure mode holds at this operating point (``stable`` if none).

        An unstable pair of a loop with integral action is classified by the PD mode it
        continues to (:func:`crossing_mode`), as the critical-speed search does.
        """
        if self.equilibrium.locked:
            return MAGNET_LOCK
        if self.largest_real_part >= 0.0:
            if self.equilibrium_params is None:
                return classify_eigenvalue(self.critical.value)
            eq = self.equilibrium
            return crossing_mode(self.equilibrium_params, eq.k_i, eq.k_c, self.gains,
                                 self.control_period, self.delay_samples, self.critical.value)
        return STABLE

    def mode_shape(self) -> dict:
        """Mechanical part of the critical mode, heave-equivalent and normalised.

        Pitch components are multiplied by a characteristic length (car body:
        outermost magnet position; frames: outermost magnet on the frame) so all
        ten entries are displacements in m, then scaled so the largest has
        magnitude 1. Returns {dof: (magnitude, phase_deg)}.
        """
        M = self._matrix
        w, V = np.linalg.eig(M)
        target = self.critical.z if self.z is not None else self.critical.value
        i = int(np.argmin(np.abs(w - target)))
        v = V[:model.N_DOF, i]
        p = self.equilibrium_params
        scale = np.ones(model.N_DOF)
        scale[1] = float(np.max(np.abs(p.magnet_x)))
        scale[3::2] = float(np.max(np.abs(p.l_e)))
        v = v * scale
        k = int(np.argmax(np.abs(v)))
        v = v / v[k]
        return {name: (float(abs(c)), float(np.degrees(np.angle(c))))
                for name, c in zip(model.DOF_NAMES, v)}


def eigen_analysis(params: VehicleParams, eq: model.Equilibrium, gains,
                   control_period: float | None = None, delay_samples: int = 0) -> EigenAnalysis:
    """Closed-loop eigenvalues at equilibrium ``eq`` (continuous, or sampled at T with
    ``delay_samples`` control periods of computation delay)."""
    gains = model.simplify_gains(gains)
    T = None if control_period is None else float(control_period)
    d = check_delay(delay_samples, T)
    M = loop_matrix(params, eq.k_i, eq.k_c, gains, T, d)
    if T is None:
        return EigenAnalysis(np.linalg.eigvals(M), None, eq, gains, None, M, params, 0)
    z = np.linalg.eigvals(M)
    with np.errstate(divide="ignore"):
        lam = np.log(z.astype(complex)) / T
    return EigenAnalysis(lam, z, eq, gains, T, M, params, d)


def operating_point(params: VehicleParams, speed_kmh: float, cl: float, cth: float,
                    gains, control_rate_hz: float | None = None,
                    delay_samples: int = 0) -> EigenAnalysis:
    """Eigen-analysis at a speed (km/h) and aerodynamic coefficients."""
    eq = model.equilibrium(params, model.aero_load(params, speed_kmh * KMH, cl, cth))
    T = None if not control_rate_hz else 1.0 / control_rate_hz
    return eigen_analysis(params, eq, gains, T, delay_samples)


