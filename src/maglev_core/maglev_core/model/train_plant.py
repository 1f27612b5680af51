"""A train of cars as a nonlinear time-stepping plant (no ROS): N :class:`NonlinearPlant` cars
(Eq. 5 magnets, gap-dependent inductance, the mechanical stop) integrated together, the couplers
of :mod:`maglev_core.model.train` a real spring and damper between adjacent car bodies.

The couplers are unstretched with every car body at its no-load static position; each car's real
aero load acts on its body, so the couplers' static forces come out of the dynamics. :meth:`reset`
starts at the train's equilibrium: the car bodies where springs and couplers balance the loads,
every coil at its current of the car's effective load (the linear model's operating point).
A flat guideway (no irregularity input).
"""
from __future__ import annotations

import numpy as np

from maglev_core import model
from maglev_core.model.params import VehicleParams
from maglev_core.model.plant import CONTACT_ZONE, CONTACT_SUBSTEPS, STOP_TOLERANCE_M, NonlinearPlant
from maglev_core.model.train import Train

_N = 2 * model.N_DOF + model.N_MAGNETS        # 36 packed states per car: q, q', I


def static_train(params: VehicleParams, train: Train, loads) -> tuple:
    """``(body, effective_loads)`` of a train at rest under each car's real load ``loads``
    (AeroLoad, car 1 first): the car bodies' static (z_i, theta_i) (2N,; m, rad, down and
    front-down +) where the secondary springs (frames at the nominal gap) and the couplers balance
    the loads, and each car's load plus what the couplers exert on its body there: the load its
    magnets carry at the train's equilibrium (what the loop is linearised about, and what a frame
    controller's feedforward R I0 must hold)."""
    loads = list(loads)
    n = train.n_cars
    if len(loads) != n:
        raise ValueError(f"{len(loads)} loads for a train of {n} cars")
    f = np.empty(2 * n)                # generalised forces on (z_i, theta_i), down and front-down +
    f[0::2] = [-ld.lift for ld in loads]
    f[1::2] = [ld.moment for ld in loads]
    Kc = train.coupler_matrices()[0]
    body = np.linalg.solve(np.kron(np.eye(n), model.structure(params).Ks[:2, :2]) + Kc, f)
    fc = -Kc @ body                    # what the couplers exert on each body (down, front-down +)
    return body, [model.AeroLoad(ld.lift - fc[2 * i], ld.moment + fc[2 * i + 1]) for i, ld in enumerate(loads)]


class TrainPlant:
    """Nonlinear train (module docstring). Voltages, gaps, rates and currents are arrays of
    16 N, car by car in the order f1m1..f4m4 of each."""

    kind = "nonlinear"

    def __init__(self, params: VehicleParams, train: Train, substeps: int = 1, stop_gap: float = 0.0):
        self.p, self.train = params, train
        self.cars = [NonlinearPlant(params, substeps=1, stop_gap=stop_gap) for _ in range(train.n_cars)]
        self.substeps = int(substeps)
        self.stop_gap = float(stop_gap)
        self._Kc, self._Cc = train.coupler_matrices()
        self._minv = model.structure(params).M_inv[:2]
        self._y = np.zeros(_N * train.n_cars)
        self.time = 0.0
        self.speed_mps = 0.0

    def set_speed(self, speed_mps: float):
        """The train's speed: every car's real aero load (Eq. 4 with its own coefficients)."""
        self.speed_mps = float(speed_mps)
        for car, (cl, cth) in zip(self.cars, self.train.cars):
            car.set_load(model.aero_load(self.p, self.speed_mps, cl, cth))

    def set_loads(self, loads):
        """Each car's real aero load (a list of N :class:`AeroLoad`, car 1 first): what an aero
        node publishes per car; :meth:`set_speed` sets the loads of the train's coefficients."""
        loads = list(loads)
        if len(loads) != self.train.n_cars:
            raise ValueError(f"{len(loads)} loads for a train of {self.train.n_cars} cars")
        for car, ld in zip(self.cars, loads):
            car.set_load(ld)

    @property
    def loads(self) -> list:
        return [c.load for c in self.cars]

    def reset(self, speed_mps: float, displacements: dict | None = None, car: int = 1):
        """Start at the train's equilibrium at ``speed_mps`` plus displacements of car ``car``."""
        self.set_speed(speed_mps)
        body = self.train.body_positions(self.p, model.dynamic_pressure(self.p, self.speed_mps))
        self._start(body, self.train.loads(self.p, self.speed_mps), displacements, car)

    def reset_loads(self, loads, displacements: dict | None = None, car: int = 1):
        """Start at the train's equilibrium under each car's real load ``loads`` (as
        :meth:`set_loads`) plus displacements of car ``car``: the car bodies where the springs and
        couplers balance the loads, every coil at the current of its car's effective load
        (:func:`static_train`)."""
        self.set_loads(loads)
        body, eff = static_train(self.p, self.train, self.loads)
        self._start(body, eff, displacements, car)

    def _start(self, body, effective_loads, displacements, car):
        y = np.zeros_like(self._y)
        for i, ld in enumerate(effective_loads):
            eq = model.equilibrium(self.p, ld)
            yi = y[_N * i:_N * (i + 1)]
            yi[0], yi[1] = body[2 * i], body[2 * i + 1]
            yi[20:] = np.nan_to_num(eq.current.reshape(-1), nan=0.0)
        for name, v in (displacements or {}).items():
            y[_N * (int(car) - 1) + model.DOF_NAMES.index(name)] += float(v)
        self._y = y
        self.time = 0.0

    def _deriv(self, y, V):
        n = self.train.n_cars
        dy = np.empty_like(y)
        for i, c in enumerate(self.cars):
            s = slice(_N * i, _N * (i + 1))
            dy[s] = c._deriv(y[s], V[16 * i:16 * (i + 1)])
        if n > 1:
            idx = np.arange(n) * _N
            qb = np.column_stack([y[idx], y[idx + 1]]).reshape(-1)           # z_i, theta_i
            qdb = np.column_stack([y[idx + 10], y[idx + 11]]).reshape(-1)
            fb = -(self._Kc @ qb + self._Cc @ qdb)
            dy[idx + 10] += self._minv[0] * fb[0::2]
            dy[idx + 11] += self._minv[1] * fb[1::2]
        return dy

    def step(self, voltages, dt: float):
        """Advance by ``dt`` with the 16 N coil voltages held (V); RK4."""
        V = np.asarray(voltages, dtype=float)
        n = self.substeps
        if self.min_gap() < self.stop_gap + CONTACT_ZONE:
            n = max(n, CONTACT_SUBSTEPS)
        h = dt / n
        y, f = self._y, self._deriv
        for _ in range(n):
            k1 = f(y, V)
            k2 = f(y + (0.5 * h) * k1, V)
            k3 = f(y + (0.5 * h) * k2, V)
            k4 = f(y + h * k3, V)
            y = y + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        self._y = y
        self.time += dt

    def _car(self, i):
        return self._y[_N * i:_N * (i + 1)]

    def gaps(self) -> np.ndarray:
        H = model.structure(self.p).H
        return np.concatenate([self.p.delta0 + H @ self._car(i)[:10] for i in range(self.train.n_cars)])

    def gap_rates(self) -> np.ndarray:
        H = model.structure(self.p).H
        return np.concatenate([H @ self._car(i)[10:20] for i in range(self.train.n_cars)])

    def currents(self) -> np.ndarray:
        return np.concatenate([self._car(i)[20:] for i in range(self.train.n_cars)])

    def min_gap(self) -> float:
        return float(self.gaps().min())

    def at_stop(self, tol: float = STOP_TOLERANCE_M) -> np.ndarray:
        return self.gaps() <= self.stop_gap + tol

    def is_finite(self) -> bool:
        return bool(np.isfinite(self._y).all())
