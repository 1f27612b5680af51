"""The aerodynamic load (Eq. 4) and the equilibrium it sets: magnet forces, currents and
the linearisation constants k_i, k_c (Eqs. 6, 12, 13), magnet lock (Eq. 14)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maglev_core.model.params import VehicleParams


@dataclass(frozen=True)
class AeroLoad:
    """Steady aerodynamic load on the car body (Eq. 4).

    lift : N, positive upward (unloads the magnets)
    moment : N m, positive loads the front magnets (Eqs. 12-13 as printed)
    """

    lift: float
    moment: float


KMH = 1.0 / 3.6  # m/s per km/h


def dynamic_pressure(params: VehicleParams, speed_mps: float) -> float:
    """q = rho v^2 / 2, Pa."""
    return 0.5 * params.rho * speed_mps * speed_mps


def speed_from_dynamic_pressure(params: VehicleParams, q: float) -> float:
    """Inverse of :func:`dynamic_pressure`, m/s."""
    return math.sqrt(max(2.0 * q / params.rho, 0.0))


def aero_load(params: VehicleParams, speed_mps: float, cl: float, cth: float) -> AeroLoad:
    """Eq. (4): F_Az = C_L q A_v, M_Atheta = C_theta q A_v L."""
    q = dynamic_pressure(params, speed_mps)
    return AeroLoad(lift=cl * q * params.A_v, moment=cth * q * params.A_v * params.L_ref)


# --------------------------------------------------------------------------
# equilibrium (Eqs. 6, 12, 13, 14)
# --------------------------------------------------------------------------
def moment_distribution(params: VehicleParams) -> np.ndarray:
    """Share of the pitching moment carried by each magnet, x_jk / sum x^2 (1/m).

    Eq. (12) is the same as distributing the moment linearly over all 16
    magnets (ERRATA.md), which is what this returns, shape (4, 4).
    """
    x = params.magnet_x
    return x / np.sum(x * x)


def magnet_load_slope(params: VehicleParams, cl: float, cth: float) -> np.ndarray:
    """a_jk such that F_m0,jk = W - q a_jk at dynamic pressure q (m^2), shape (4, 4)."""
    return (cl * params.A_v / params.n_magnets
            - cth * params.A_v * params.L_ref * moment_distribution(params))


def equilibrium_forces(params: VehicleParams, load: AeroLoad) -> np.ndarray:
    """Eq. (13): F_m0,jk = m_c g/16 + m_b g/4 - F_Az/16 + dF_jk(M), N, shape (4, 4)."""
    return (params.static_magnet_load - load.lift / params.n_magnets
            + load.moment * moment_distribution(params))


def equilibrium_forces_at_pressure(params: VehicleParams, q: float, cl: float, cth: float):
    """Eq. (13) at dynamic pressure q: F_m0,jk = W - q a_jk (:func:`magnet_load_slope`)."""
    return params.static_magnet_load - q * magnet_load_slope(params, cl, cth)


@dataclass(frozen=True)
class Equilibrium:
    """Equilibrium of every magnet at one aerodynamic load.

    Arrays have shape (4, 4), indexed [frame j-1, magnet k-1].

    Attributes
    ----------
    load : AeroLoad
    force : equilibrium magnet force F_m0,jk, N (Eq. 13)
    current : equilibrium coil current I0,jk, A (Eq. 6); NaN where F_m0 <= 0
    k_i : force/current gain, N/A (Eq. 6); 0 where F_m0 <= 0
    k_c : force/gap stiffness, N/m (Eq. 6); 2 F_m0/delta0
    """

    load: AeroLoad
    force: np.ndarray
    current: np.ndarray
    k_i: np.ndarray
    k_c: np.ndarray

    @property
    def locked(self) -> bool:
        """Eq. (14) violated: some F_m0,jk <= 0 (failure mode 3, magnet lock)."""
        return bool(np.any(self.force <= 0.0))

    @property
    def weakest_magnet(self) -> tuple:
        """(j, k), 1-based, of the magnet with the smallest equilibrium force."""
        j, k = np.unravel_index(int(np.argmin(self.force)), self.force.shape)
        return int(j) + 1, int(k) + 1

    @property
    def min_force(self) -> float:
        return float(np.min(self.force))


def static_car_body_offset(params: VehicleParams, load: AeroLoad):
    """Heave and pitch of the car body that balance the load with all gaps at delta0."""
    x = np.array([lc + lb for lc in params.l_c for lb in params.l_b])
    z_c = -load.lift / (len(x) * params.k_s)
    th_c = load.moment / (params.k_s * float(np.sum(x * x)))
    return z_c, th_c


def equilibrium(params: VehicleParams, load: AeroLoad) -> Equilibrium:
    """Equilibrium forces, currents and linearisation constants (Eqs. 6, 13)."""
    force = equilibrium_forces(params, load)
    return _equilibrium_from_forces(params, load, force)


def linearisation_constants(params: VehicleParams, force):
    """Eq. (6) at equilibrium forces ``force`` (N): ``(k_i, k_c)``.

    k_i = N sqrt(mu0 A F)/delta0 (= mu0 A N^2 I0/(2 delta0^2)), 0 where F <= 0;
    k_c = 2 F/delta0 (= mu0 A N^2 I0^2/(2 delta0^3)). Both from the one F, so that
    k_i^2 = k_c L0 holds exactly (ERRATA.md: the loop is hypersensitive to it).
    """
    force = np.asarray(force, dtype=float)
    root = np.sqrt(np.clip(force, 0.0, None))
    k_i = params.N_m * math.sqrt(params.mu0 * params.A_m) / params.delta0 * root
    k_c = 2.0 * force / params.delta0
    return k_i, k_c


def _equilibrium_from_forces(params, load, force):
    # I0 = 2 delta0/N sqrt(F/(mu0 A)), from the same F as k_i and k_c
    root = np.sqrt(np.clip(force, 0.0, None))
    current = np.where(force > 0.0,
                       2.0 * params.delta0 / params.N_m * root / math.sqrt(params.mu0 * params.A_m),
                       np.nan)
    k_i, k_c = linearisation_constants(params, force)
    return Equilibrium(load=load, force=force, current=current, k_i=k_i, k_c=k_c)


def equilibrium_at_pressure(params: VehicleParams, q: float, cl: float, cth: float) -> Equilibrium:
    load = AeroLoad(lift=cl * q * params.A_v, moment=cth * q * params.A_v * params.L_ref)
    return equilibrium(params, load)


def magnet_lock_pressure(params: VehicleParams, cl: float, cth: float):
    """Smallest dynamic pressure at which some F_m0,jk reaches 0, and that magnet.

    Returns ``(q_lock, (j, k))``, or ``(inf, None)`` when the load never
    unloads a magnet.
    """
    a = magnet_load_slope(params, cl, cth)
    amax = float(np.max(a))
    if amax <= 0.0:
        return math.inf, None
    j, k = np.unravel_index(int(np.argmax(a)), a.shape)
    return params.static_magnet_load / amax, (int(j) + 1, int(k) + 1)
