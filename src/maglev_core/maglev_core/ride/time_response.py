"""The time response of the car body over a guideway profile (the loop of
:mod:`maglev_core.ride.quality` driven in time: continuous, or sampled with hold and delay), and
the ride indices of the recorded signal."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from maglev_core.ride import guideway as gw
from maglev_core.model.params import VehicleParams
from maglev_core.model.statespace import foh
from maglev_core.ride.indices import SPERLING_RECORD_S, indices_from_signal
from maglev_core.ride.quality import POINTS, guideway_loop, point_positions


@dataclass(frozen=True)
class RideTimeResponse:
    """The linear loop's response to a guideway profile.

    t : (n,) s; accel : point -> (n,) car-body acceleration (m/s^2, positive down);
    r : (n, 16) the magnets' guideway displacement; gap : (n, 16) gap fluctuation s - r (m)
    """

    t: np.ndarray
    accel: dict
    r: np.ndarray
    gap: np.ndarray
    speed_kmh: float
    control_rate_hz: float | None
    delay_samples: int
    x: np.ndarray = field(default=None, repr=False, compare=False)   # (n, 36) states of Eq. (16)
    r_rate: np.ndarray = field(default=None, repr=False, compare=False)  # (n, 16) dr/dt

    @property
    def current(self):
        """(n, 16) coil current fluctuations i_jk (A)."""
        return self.x[:, 20:36]

    @property
    def body_accel(self):
        """(n, 2) z_c'' (m/s^2) and theta_c'' (rad/s^2)."""
        return self._body_acc

    def indices(self, point="centre", skip_s: float = 0.0, record_s: float = SPERLING_RECORD_S):
        sel = self.t >= self.t[0] + skip_s
        return indices_from_signal(self.t[sel], self.accel[point][sel], record_s)

    def fundamental(self, freq_hz: float, point="centre", skip_s: float = 0.0) -> complex:
        """Complex amplitude of the component at ``freq_hz`` (over whole periods after ``skip_s``)."""
        t, a = self.t, self.accel[point]
        per = 1.0 / freq_hz
        t0 = t[0] + skip_s
        m = int((t[-1] - t0) / per)
        sel = (t >= t0 - 1e-12) & (t < t0 + m * per - 1e-9)
        return complex(2.0 * np.mean(a[sel] * np.exp(-2j * math.pi * freq_hz * t[sel])))

    def plot(self, point="centre", ax=None, title=None):
        from maglev_core.plot.ride import plot_ride_time
        return plot_ride_time(self, point=point, ax=ax, title=title)


def time_response(params: VehicleParams, speed_kmh: float, cl: float, cth: float, gains, profile,
                  duration_s: float, control_rate_hz=None, delay_samples: int = 0, dt: float | None = None,
                  substeps: int = 10, start_m: float = 0.0, points=POINTS) -> RideTimeResponse:
    """Time history of the linear loop driven by a guideway profile, from rest.

    Continuous control: exact discretisation over ``dt`` (default 1 ms) with the
    magnets' r and dr/dt linear over each step. Sampled control: the plant
    advanced ``substeps`` times per control period (voltage held, r and dr/dt
    linear over each substep), the controller fed the gaps of ``delay_samples``
    periods before.
    """
    loop = guideway_loop(params, speed_kmh, cl, cth, gains)
    pos = point_positions(params)
    xs = [pos[p] if isinstance(p, str) else float(p) for p in points]
    names = [p if isinstance(p, str) else f"x={float(p):g}" for p in points]
    v = loop.speed_mps
    inp = gw.GuidewayInput(profile, params, start_m)
    d = int(delay_samples)
    if not control_rate_hz:
        h = float(dt or 1e-3)
        steps = int(round(duration_s / h))
        t = np.arange(steps + 1) * h
        W = np.hstack(inp.series(start_m + v * t, v))
        Acl, Ecl = loop.continuous_closed_loop()
        Phi, G0, G1 = foh(Acl, Ecl, h)
        drive = W[:-1] @ (G0 - G1).T + W[1:] @ G1.T
        Z = np.zeros((steps + 1, Acl.shape[0]))
        PhiT = Phi.T
        for k in range(steps):
            Z[k + 1] = Z[k] @ PhiT + drive[k]
        dZ = Z @ Acl.T + W @ Ecl.T
        acc = dZ @ loop.body_rows(xs, Acl.shape[0]).T
        X = Z[:, :36]
    else:
        T = 1.0 / float(control_rate_hz)
        m = max(1, int(substeps))
        h = T / m
        periods = int(round(duration_s / T))
        nfine = periods * m
        t = np.arange(nfine + 1) * h
        W = np.hstack(inp.series(start_m + v * t, v))
        Phi, G0, G1 = foh(loop.A, np.hstack([loop.Bu, loop.Ew]), h)
        G0u, Gw0, Gw1 = G0[:, :16], (G0[:, 16:] - G1[:, 16:]), G1[:, 16:]
        PhiT = Phi.T
        # one control period: x_(k+1) = PhiP x_k + GamP u_k + drive_k
        PhiP, GamP = np.eye(36), np.zeros((36, 16))
        drive = np.zeros((periods, 36))
        idx = np.arange(periods) * m
        for i in range(m):
            PhiP, GamP = Phi @ PhiP, Phi @ GamP + G0u
            drive = drive @ PhiT + W[idx + i] @ Gw0.T + W[idx + i + 1] @ Gw1.T
        Xs = np.zeros((periods + 1, 36))
        U = np.zeros((periods, 16))
        xi = np.zeros(16)
        hist = [np.zeros(16)] * d
        Cs, Cv = loop.Cs, loop.Cv
        for k in range(periods):
            j = k * m
            e_s = Cs @ Xs[k] - W[j, :16]
            c = loop.kp * e_s + loop.kd * (Cv @ Xs[k] - W[j, 16:]) + loop.ki * xi
            xi = xi + T * e_s
            hist.append(c)
            u = hist.pop(0)
            U[k] = u
            Xs[k + 1] = PhiP @ Xs[k] + GamP @ u + drive[k]
        # the states between the samples
        X = np.zeros((nfine + 1, 36))
        X[idx] = Xs[:-1]
        X[-1] = Xs[-1]
        Uf = np.zeros((nfine + 1, 16))
        cur = Xs[:-1].copy()
        for i in range(m):
            Uf[idx + i] = U
            if i < m - 1:
                cur = cur @ PhiT + U @ G0u.T + W[idx + i] @ Gw0.T + W[idx + i + 1] @ Gw1.T
                X[idx + i + 1] = cur
        Uf[-1] = U[-1] if periods else 0.0
        dX = X @ loop.A.T + Uf @ loop.Bu.T + W @ loop.Ew.T
        acc = dX @ loop.body_rows(xs, 36).T
    gap = X @ loop.Cs.T - W[:, :16]
    out = RideTimeResponse(t, {n: acc[:, i] for i, n in enumerate(names)}, W[:, :16].copy(), gap,
                           float(speed_kmh), control_rate_hz, d, x=X, r_rate=W[:, 16:].copy())
    object.__setattr__(out, "_body_acc", (dZ if not control_rate_hz else dX)[:, [1, 3]])
    return out
