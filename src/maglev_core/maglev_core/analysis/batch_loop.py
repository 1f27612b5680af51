"""Many nonlinear closed loops stepped together: one car per row, the same vehicle and period.

:class:`BatchLoop` is :class:`maglev_core.analysis.event.ClosedLoop` for N independent points at
once (each its own speed, C_L, C_theta, gains and initial heave), with the steady load held: the
core's nonlinear plant (:class:`maglev_core.model.plant.NonlinearPlant`, its matrices and its RK4
with the stop's short substeps) closed by the PD/PID law of :mod:`maglev_core.laws` (the
equilibrium voltage R I0 as feedforward, ``ki`` on the forward-Euler sum of the gap error), a
computation delay of d periods and the vehicle file's chopper limits. The rows' arithmetic is the
serial loop's, stacked: a test holds the two to 1e-9 of the gap. Rows can be dropped when their
outcome is known (:meth:`keep`), so a batch costs what its slowest row costs.

``continuous=True`` closes the paper's continuous loop instead (Eq. 11 without a sampler): the law
is evaluated from the state at every stage of the RK4 step ``T`` (the voltage is no longer held),
with the integral of the gap error as 16 more states for PID; no delay then.
"""
from __future__ import annotations

from collections import deque

import numpy as np

from maglev_core import model
from maglev_core.errors import EventError
from maglev_core.model.params import VehicleParams
from maglev_core.model.plant import CONTACT_SUBSTEPS, CONTACT_ZONE, NonlinearPlant, magnet_forces


class BatchLoop:
    """N closed loops (rows) of one vehicle at period ``T`` with ``delay_samples`` of delay.

    Parameters
    ----------
    speeds_kmh, cl, cth : (N,) the steady load of each row (Eq. 4)
    gains : (N, 3) kp, kd, ki of each row (the same on every magnet)
    T : control period, s
    initial : (N,) heave of frame 1 at t = 0, m (the scenario's ``disturbance: {z_b1: ...}``)
    """

    def __init__(self, params: VehicleParams, speeds_kmh, cl, cth, gains, T: float,
                 delay_samples: int = 0, initial=None, continuous: bool = False):
        speeds_kmh, cl, cth = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (speeds_kmh, cl, cth))
        gains = np.atleast_2d(np.asarray(gains, dtype=float))
        n = len(speeds_kmh)
        if not (len(cl) == len(cth) == len(gains) == n) or gains.shape[1] != 3:
            raise ValueError("BatchLoop: speeds, cl, cth (N,) and gains (N, 3) must match")
        initial = np.zeros(n) if initial is None else np.broadcast_to(np.asarray(initial, dtype=float), (n,))
        self.params, self.T = params, float(T)
        self.continuous = bool(continuous)
        if self.continuous and delay_samples:
            raise ValueError("BatchLoop: a continuous loop has no computation delay (delay_samples 0)")
        pl = NonlinearPlant(params, voltage_limit=params.voltage_limit, current_limit=params.current_limit)
        self._pl = pl
        self._H = pl._H
        self._HT = pl._HT.copy()
        self._H2T = pl._H2.T.copy()
        self._BqT = pl._Bq.T.copy()
        self._BfT = pl._Bf.T.copy()
        self.Y = np.empty((n, 36))
        self.ext = np.empty((n, model.N_DOF))
        self.ff = np.empty((n, params.n_magnets))
        for i in range(n):
            load = model.aero_load(params, speeds_kmh[i] * model.KMH, cl[i], cth[i])
            pl.reset(load, {"z_b1": float(initial[i])} if initial[i] else None)
            self.Y[i] = pl._y
            self.ext[i] = pl._ext_acc
            eq = model.equilibrium(params, load)
            self.ff[i] = params.R * np.nan_to_num(eq.current.reshape(-1), nan=0.0)
        self.kp, self.kd, self.ki = (gains[:, c:c + 1].copy() for c in range(3))
        self.integral = np.zeros((n, params.n_magnets))
        self._pid = bool(np.any(self.ki != 0.0))
        if self.continuous and self._pid:      # the integrals ride in the state
            self.Y = np.hstack([self.Y, np.zeros((n, params.n_magnets))])
        self.queue = deque([params.R * self.Y[:, 20:36].copy() for _ in range(int(delay_samples))])
        #: the original index of each row still stepped
        self.rows = np.arange(n)
        self.k = 0

    @property
    def t(self) -> float:
        return self.k * self.T

    def gaps(self) -> np.ndarray:
        """(rows, 16) gaps now, m."""
        return self.params.delta0 + self.Y[:, :10] @ self._HT

    def keep(self, mask):
        """Go on with the rows where ``mask`` is true only."""
        mask = np.asarray(mask, dtype=bool)
        for a in ("Y", "ext", "ff", "kp", "kd", "ki", "integral", "rows"):
            setattr(self, a, getattr(self, a)[mask])
        self.queue = deque(q[mask] for q in self.queue)

    def step(self):
        """One control period: the laws' voltages from the gaps now, through the delay queue,
        held over the period (the serial loop's ``advance(voltages())``)."""
        p = self.params
        if self.continuous:
            self._advance(None)
            return
        e = (p.delta0 + self.Y[:, :10] @ self._HT) - p.delta0     # as the laws see it
        rate = self.Y[:, 10:20] @ self._HT
        V = self.ff + self.kp * e + self.kd * rate
        if self._pid:
            V = V + self.ki * self.integral
            self.integral += self.T * e
        if self.queue:
            self.queue.append(V)
            V = self.queue.popleft()
        if p.voltage_limit is not None:
            V = np.clip(V, -p.voltage_limit, p.voltage_limit)
        self._advance(V)

    def _advance(self, V):
        """One period T of RK4 (V held; None: the continuous law in every stage), with short
        substeps for the rows near the stop."""
        p = self.params
        near = (p.delta0 + (self.Y[:, :10] @ self._HT).min(axis=1)) < self._pl.stop_gap + CONTACT_ZONE
        if near.any():                       # the stiff stop needs short steps (as the plant)
            far = ~near
            if far.any():
                self.Y[far] = self._rk4(self.Y[far], None if V is None else V[far], self.ext[far], 1, far)
            self.Y[near] = self._rk4(self.Y[near], None if V is None else V[near], self.ext[near],
                                     CONTACT_SUBSTEPS, near)
        else:
            self.Y = self._rk4(self.Y, V, self.ext, 1, None)
        if not np.isfinite(self.Y).all():
            bad = int(self.rows[np.argmax(~np.isfinite(self.Y).all(axis=1))])
            raise EventError(f"the nonlinear plant of point {bad} diverged at t = {self.t:.4f} s")
        self.k += 1

    def _rk4(self, Y, V, ext, n, rows):
        h = self.T / n
        lim = self.params.current_limit
        f = self._deriv
        law = None if V is not None else self._law(rows)
        for _ in range(n):
            k1 = f(Y, V, ext, law)
            k2 = f(Y + (0.5 * h) * k1, V, ext, law)
            k3 = f(Y + (0.5 * h) * k2, V, ext, law)
            k4 = f(Y + h * k3, V, ext, law)
            Y = Y + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
            if lim is not None:
                np.clip(Y[:, 20:36], -lim, lim, out=Y[:, 20:36])
        return Y

    def _law(self, rows):
        """The continuous law's (ff, kp, kd, ki) of the rows stepped (None: all)."""
        sel = (lambda a: a) if rows is None else (lambda a: a[rows])   # noqa: E731
        return sel(self.ff), sel(self.kp), sel(self.kd), sel(self.ki)

    def _deriv(self, Y, V, ext, law=None):
        """dY/dt, row by row the plant's ``_deriv`` on a flat guideway (with ``law``: the
        continuous law's voltage from this state, and the integrals' rates)."""
        pl = self._pl
        gr = Y[:, :20] @ self._H2T
        gap = self.params.delta0 + gr[:, :16]
        rate = gr[:, 16:]
        if law is not None:
            ff, kp, kd, ki = law
            e = gr[:, :16]
            V = ff + kp * e + kd * rate
            if self._pid:
                V = V + ki * Y[:, 36:52]
            if self.params.voltage_limit is not None:
                V = np.clip(V, -self.params.voltage_limit, self.params.voltage_limit)
        current = Y[:, 20:36]
        force, geff, ratio = magnet_forces(pl._Cf, current, gap, rate, pl.stop_gap)
        dY = np.empty_like(Y)
        dY[:, :10] = Y[:, 10:20]
        dY[:, 10:20] = ext + Y[:, :20] @ self._BqT + force @ self._BfT
        dY[:, 20:36] = (V - self.params.R * current) * geff * pl._inv_2Cf + ratio * rate
        if Y.shape[1] > 36:
            dY[:, 36:] = gr[:, :16]
        return dY
