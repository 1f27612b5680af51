"""Linear time responses of the closed loop by exact discretisation.

Continuous control: x_{n+1} = e^{A_cl dt} x_n, exact at the sample instants.
Sampled control at period T: the plant of Eq. (15) advanced exactly over
each period with the voltage computed at its start held (zero-order hold),
the same loop the ROS controllers close.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maglev_core import model
from maglev_core.model import N_MAGNETS, N_STATES, Gains
from maglev_core.model.params import VehicleParams
from maglev_core.model.statespace import zoh


@dataclass(frozen=True)
class TimeResponse:
    """Gap and coil-current fluctuations of all 16 magnets over time.

    Attributes
    ----------
    t : (n,) s
    gap : (n, 16) gap fluctuation s_jk, m (columns ``names``)
    current : (n, 16) coil current fluctuation i_jk, A
    names : ``f{j}m{k}``; magnet number 4(j-1)+k is the paper's "magnet n"
    """

    t: np.ndarray
    gap: np.ndarray
    current: np.ndarray
    names: tuple
    speed_kmh: float
    cl: float
    cth: float
    gains: object
    control_rate_hz: float | None
    delay_samples: int = 0

    def envelope_growth_rate(self, magnet: int | str = 5) -> float:
        """Growth rate (1/s) of the gap envelope of one magnet over the second half.

        Fits log of the running peak of |gap| per quarter of the record.
        """
        s = np.abs(self._column(magnet))
        n = len(s)
        h = n // 2
        q = max((n - h) // 4, 1)
        peaks, times = [], []
        for i in range(h, n - q + 1, q):
            seg = s[i:i + q]
            j = int(np.argmax(seg))
            peaks.append(max(seg[j], 1e-300))
            times.append(self.t[i + j])
        if len(peaks) < 2:
            return 0.0
        return float(np.polyfit(times, np.log(peaks), 1)[0])

    def sign_changes(self, magnet: int | str = 5) -> int:
        """Zero crossings of one magnet's gap fluctuation after the first 10 % of the record."""
        s = self._column(magnet)
        s = s[len(s) // 10:]
        s = s[np.abs(s) > 1e-15]
        return int(np.count_nonzero(np.diff(np.sign(s)) != 0))

    def _column(self, magnet):
        if isinstance(magnet, str):
            return self.gap[:, self.names.index(magnet)]
        return self.gap[:, int(magnet) - 1]

    def to_rows(self) -> list:
        return [{"t_s": float(t), **{f"gap_{n}_m": float(g) for n, g in zip(self.names, grow)},
                 **{f"current_{n}_a": float(c) for n, c in zip(self.names, crow)}}
                for t, grow, crow in zip(self.t, self.gap, self.current)]

    def plot(self, magnets=(5,), ax=None, title=None):
        from maglev_core.plot.figures import plot_time_response
        return plot_time_response(self, magnets=magnets, ax=ax, title=title)


def initial_state(params: VehicleParams, n_states: int, **displacements) -> np.ndarray:
    """State vector with given mechanical displacements, e.g. ``z_b1=1e-4`` (m or rad)."""
    x = np.zeros(n_states)
    for name, value in displacements.items():
        if name not in model.DOF_NAMES:
            raise ValueError(f"unknown degree of freedom {name!r}; "
                             f"choose from {', '.join(model.DOF_NAMES)}")
        x[2 * model.DOF_NAMES.index(name)] = float(value)
    return x


def closed_loop_transition(params: VehicleParams, speed_kmh: float, cl: float, cth: float,
                           gains, control_rate_hz: float | None = None, dt: float = 1e-3,
                           delay_samples: int = 0):
    """``(F, equilibrium, step)``: x_{n+1} = F x_n of the closed loop of Eq. (15) at one speed,
    sampled at ``control_rate_hz`` (zero-order hold; step = T) or, continuous, exact over
    ``dt``. Raises ValueError where Eq. (14) fails (no linearisation exists).

    State: the 36 of Eq. (16), then the 16 gap integrals with integral action, then with a
    computation delay of d samples the 16 voltages of each of the last d samples not yet
    applied (the voltage held over [t_k, t_k + T) is computed from the state at t_(k-d)).
    """
    from scipy.linalg import expm
    from maglev_core.analysis.eigen import check_delay
    eq = model.equilibrium(params, model.aero_load(params, speed_kmh * model.KMH, cl, cth))
    if eq.locked:
        j, k = eq.weakest_magnet
        raise ValueError(f"magnet f{j}m{k} has no equilibrium force at {speed_kmh} km/h "
                         "(Eq. 14 violated): no linearisation exists")
    gains = model.simplify_gains(gains)
    ss = model.state_space(params, eq, gains)
    if not control_rate_hz:
        check_delay(delay_samples, None)
        return expm(ss.A_cl * dt), eq, dt
    T = 1.0 / control_rate_hz
    d = check_delay(delay_samples, T)
    Phi, Gam = zoh(ss.A, ss.B, T)
    Gu = Gam[:, 20:36]                                  # voltage -> state over one period
    Ku = ss.K[20:36, :]                                 # state -> the 16 voltages
    ni = N_MAGNETS if gains.has_integral else 0
    n = N_STATES + ni + N_MAGNETS * d
    F = np.zeros((n, n))
    F[:36, :36] = Phi
    if ni:
        Cs, _ = model.gap_output_matrix(params)
        ki = gains.ki if isinstance(gains, Gains) else np.array(gains.ki)
        Ki = np.eye(16) * ki                            # voltage from the gap integrals
        F[36:52, :36] = T * Cs
        F[36:52, 36:52] = np.eye(16)
    if d == 0:
        F[:36, :36] += Gu @ Ku
        if ni:
            F[:36, 36:52] = Gu @ Ki
        return F, eq, T
    c = 36 + ni                                         # first slot: computed now
    F[:36, n - 16:n] = Gu                               # applied now: computed d samples ago
    F[c:c + 16, :36] = Ku
    if ni:
        F[c:c + 16, 36:52] = Ki
    for i in range(1, d):
        F[c + 16 * i:c + 16 * (i + 1), c + 16 * (i - 1):c + 16 * i] = np.eye(16)
    return F, eq, T


def linear_response(params: VehicleParams, speed_kmh: float, cl: float, cth: float,
                    gains, duration_s: float, dt: float = 1e-3,
                    control_rate_hz: float | None = None, initial: dict | None = None,
                    delay_samples: int = 0) -> TimeResponse:
    """Closed-loop response of Eq. (15) to an initial displacement.

    ``initial`` defaults to the paper's z_b1 = 0.1 mm (Section 5). With
    ``control_rate_hz`` the loop is sampled at that rate and ``dt`` is the
    control period.
    """
    if duration_s <= 0 or dt <= 0:
        raise ValueError("duration_s and dt must be positive")
    F, eq, step = closed_loop_transition(params, speed_kmh, cl, cth, gains, control_rate_hz, dt,
                                         delay_samples)
    n = F.shape[0]
    x = initial_state(params, n, **(initial if initial is not None else {"z_b1": 1e-4}))
    steps = int(round(duration_s / step))
    X = np.empty((steps + 1, n))
    X[0] = x
    for i in range(steps):
        X[i + 1] = F @ X[i]
    Cs, _ = model.gap_output_matrix(params, n)
    t = np.arange(steps + 1) * step
    return TimeResponse(t=t, gap=X @ Cs.T, current=X[:, 20:36].copy(),
                        names=tuple(params.magnet_names()), speed_kmh=float(speed_kmh),
                        cl=cl, cth=cth, gains=gains, control_rate_hz=control_rate_hz or None,
                        delay_samples=int(delay_samples))
