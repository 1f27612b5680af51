"""A train of cars as a nonlinear time-stepping plant (no ROS): N :class:`NonlinearPlant` cars
(Eq. 5 magnets, gap-dependent inductance, the mechanical stop) integrated together, the couplers
of :mod:`maglev_core.model.train` a real spring and damper between adjacent car bodies.

The couplers are unstretched with every car body at its no-load static position; each car's real
aero load acts on its body, so the couplers' static forces come out of the dynamics. :meth:`reset`
starts at the train's equilibrium: the car bodies where springs and couplers balance the loads,
every coil at its current of the car's effective load (the linear model's operating point).
A flat guideway (no irregularity input).

The N cars' derivatives are evaluated together (:meth:`TrainPlant._deriv`): the state is held
as the cars' mechanical states (N, 20) then their currents (N, 16), and every elementwise term
of :meth:`NonlinearPlant._deriv` (Eq. 5 forces, the stop, the coils) is one numpy operation over
all cars; only its matrix-vector products stay per car, the lone car's very products (the same
BLAS calls on the same numbers), so the train computes bit for bit what N lone cars'
derivatives plus the couplers did. RK4 runs in preallocated buffers.
"""
from __future__ import annotations

import numpy as np

from maglev_core import model
from maglev_core.model.params import VehicleParams
from maglev_core.model.plant import (CONTACT_SUBSTEPS, CONTACT_ZONE, FORCE_GAP_FLOOR, STOP_DAMPING,
                                     STOP_STIFFNESS, STOP_TOLERANCE_M, NonlinearPlant)
from maglev_core.model.train import Train, static_train

_N = 2 * model.N_DOF + model.N_MAGNETS        # 36 packed states per car: q, q', I


class TrainPlant:
    """Nonlinear train (module docstring). Voltages, gaps, rates and currents are arrays of
    16 N, car by car in the order f1m1..f4m4 of each."""

    kind = "nonlinear"

    def __init__(self, params: VehicleParams, train: Train, substeps: int = 1, stop_gap: float = 0.0):
        self.p, self.train = params, train
        self.substeps = int(substeps)
        self.stop_gap = float(stop_gap)
        n = train.n_cars
        # the lone car's constants: each car is a NonlinearPlant on a flat guideway
        car = NonlinearPlant(params, substeps=1, stop_gap=stop_gap)
        self._gravity, self._spring_preload, self._Minv = car._gravity, car._spring_preload, car._Minv
        self._H = car._H
        # [gap fluctuation (16); gap rate (16); Bq y[:20] (10)] of a car = W @ y[:20]
        self._W = np.vstack([car._H2, car._Bq])
        self._Bf = car._Bf
        self._Cf, self._inv_2Cf, self._R = car._Cf, car._inv_2Cf, params.R
        self._Kc, self._Cc = train.coupler_matrices()
        self._minv = np.tile(model.structure(params).M_inv[:2], n)     # (2N,): car bodies' z, theta
        self._loads = [car.load] * n
        self._ext_acc = np.zeros((n, model.N_DOF))       # each car's Minv * (external forces)
        for i, ld in enumerate(self._loads):
            self._set_car_load(i, ld)
        self._alloc()
        self._gaps_now = None       # the gaps of the state now, once computed (_gaps)
        self.time = 0.0
        self.speed_mps = 0.0

    def _alloc(self):
        """The state, RK4's stage state and slopes (each 36 N: the cars' q, q' (N, 20), then
        their currents (N, 16)), the derivative's temporaries, and the per-car views that the
        matrix-vector products read and write."""
        n = self.train.n_cars
        m = 20 * n
        b = lambda *shape: np.zeros(shape)  # noqa: E731
        self._S, self._Ss, self._acc = b(_N * n), b(_N * n), b(_N * n)
        self._k = [b(_N * n) for _ in range(4)]
        self._views = {}                                 # id(array) -> its views
        for a in [self._S, self._Ss, *self._k]:
            Q = a[:m].reshape(n, 20)
            # (q (N, 10), the rows [q, q'] of the cars, I (N, 16), q' (N, 10), the car bodies'
            # (z', theta') (N, 2)); in a slope: q', the rows, I', q'', the car bodies' q''
            self._views[id(a)] = (Q[:, :10], list(Q), a[m:].reshape(n, 16), Q[:, 10:20], Q[:, 10:12])
        self._Q = self._S[:m].reshape(n, 20)             # the state's [q, q'] and I (views)
        self._I = self._S[m:].reshape(n, 16)
        self._L = b(n, 42)                               # W @ y[:20] per car
        self._Lgap, self._rate, self._Lq = self._L[:, :16], self._L[:, 16:32], self._L[:, 32:]
        self._Lf = b(n, model.N_DOF)                     # Bf @ force per car
        self._gap, self._geff, self._ratio, self._force, self._tmp = (b(n, 16) for _ in range(5))
        self._cb, self._cf = b(4 * n), b(2, 2 * n)       # the car bodies' (z, theta, z', theta'); forces
        self._fb = self._cf[0].reshape(n, 2)
        idx = 20 * np.arange(n)[:, None]
        self._body_idx = np.concatenate([(idx + [0, 1]).reshape(-1), (idx + [10, 11]).reshape(-1)])
        self._rows = list(zip(self._L, self._force, self._Lf))
        self._out_rows = [(row[:10], row[10:]) for row in self._Q]
        self._out = b(n, 16)

    def _set_car_load(self, i, load):
        # NonlinearPlant.set_load
        ext = self._gravity - self._spring_preload
        ext[0] -= load.lift
        ext[1] += load.moment
        self._ext_acc[i] = self._Minv * ext
        self._loads[i] = load

    def set_speed(self, speed_mps: float):
        """The train's speed: every car's real aero load (Eq. 4 with its own coefficients)."""
        self.speed_mps = float(speed_mps)
        for i, (cl, cth) in enumerate(self.train.cars):
            self._set_car_load(i, model.aero_load(self.p, self.speed_mps, cl, cth))

    def set_loads(self, loads):
        """Each car's real aero load (a list of N :class:`AeroLoad`, car 1 first): what an aero
        node publishes per car; :meth:`set_speed` sets the loads of the train's coefficients."""
        loads = list(loads)
        if len(loads) != self.train.n_cars:
            raise ValueError(f"{len(loads)} loads for a train of {self.train.n_cars} cars")
        for i, ld in enumerate(loads):
            self._set_car_load(i, ld)

    @property
    def loads(self) -> list:
        return list(self._loads)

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
        y = np.zeros(_N * self.train.n_cars)
        for i, ld in enumerate(effective_loads):
            eq = model.equilibrium(self.p, ld)
            yi = y[_N * i:_N * (i + 1)]
            yi[0], yi[1] = body[2 * i], body[2 * i + 1]
            yi[20:] = np.nan_to_num(eq.current.reshape(-1), nan=0.0)
        for name, v in (displacements or {}).items():
            y[_N * (int(car) - 1) + model.DOF_NAMES.index(name)] += float(v)
        y = y.reshape(-1, _N)
        self._Q[:], self._I[:] = y[:, :20], y[:, 20:]
        self._gaps_now = None
        self.time = 0.0

    @property
    def _y(self) -> np.ndarray:
        """The packed state (36 N): car by car q (10), q' (10), I (16) (a copy)."""
        return np.hstack([self._Q, self._I]).reshape(-1)

    def _deriv(self, S, V, D):
        """dy/dt into ``D`` of the state ``S`` (the state or RK4's stage state; the layout of
        :meth:`_alloc`) with the voltages ``V`` (N, 16) held: :meth:`NonlinearPlant._deriv` of
        every car (flat guideway) in one pass, then the couplers' forces on the car bodies."""
        _, qs, I, qd, _ = self._views[id(S)]
        dq, _, dI, acc, acc_body = self._views[id(D)]
        dot_W, dot_Bf = self._W.dot, self._Bf.dot
        rows = self._rows
        for qi, (Li, _, _) in zip(qs, rows):
            dot_W(qi, Li)
        gap = np.add(self._Lgap, self.p.delta0, out=self._gap)
        geff = self._geff
        if self.stop_gap:
            np.maximum(np.subtract(gap, self.stop_gap, out=geff), FORCE_GAP_FLOOR, out=geff)
        else:                                            # gap - 0.0 is gap
            np.maximum(gap, FORCE_GAP_FLOOR, out=geff)
        ratio = np.divide(I, geff, out=self._ratio)
        force = np.multiply(self._Cf, ratio, out=self._force)
        force *= ratio
        rate = self._rate
        if gap.min() < self.stop_gap:
            pen = self.stop_gap - gap
            contact = np.where(pen > 0.0, STOP_STIFFNESS * pen - STOP_DAMPING * rate, 0.0)
            force -= np.maximum(contact, 0.0)
        for _, Fi, Lfi in rows:
            dot_Bf(Fi, Lfi)
        np.copyto(dq, qd)
        np.add(self._ext_acc, self._Lq, out=acc)
        acc += self._Lf
        if len(rows) > 1:
            # the couplers: minv * -(Kc qb + Cc qb'), qb the car bodies' (z_i, theta_i)
            n2 = 2 * len(rows)
            cb, cf = self._cb, self._cf
            np.take(S, self._body_idx, out=cb, mode="clip")
            self._Kc.dot(cb[:n2], cf[0])
            self._Cc.dot(cb[n2:], cf[1])
            fb = cf[0]
            fb += cf[1]
            fb *= self._minv
            acc_body -= self._fb                         # + minv * -(...): the same number
        # dI/dt = (V - R I)/L(delta) + I delta'/delta, L = 2 Cf / delta
        np.multiply(self._R, I, out=dI)
        np.subtract(V, dI, out=dI)
        dI *= geff
        dI *= self._inv_2Cf
        dI += np.multiply(ratio, rate, out=self._tmp)

    def step(self, voltages, dt: float):
        """Advance by ``dt`` with the 16 N coil voltages held (V); RK4."""
        V = np.asarray(voltages, dtype=float).reshape(self.train.n_cars, 16)
        n = self.substeps
        if self.min_gap() < self.stop_gap + CONTACT_ZONE:
            n = max(n, CONTACT_SUBSTEPS)
        h = dt / n
        f = self._deriv
        k1, k2, k3, k4 = self._k
        S, Ss, acc = self._S, self._Ss, self._acc
        add, mul = np.add, np.multiply
        for _ in range(n):
            f(S, V, k1)
            f(add(S, mul(0.5 * h, k1, out=Ss), out=Ss), V, k2)
            f(add(S, mul(0.5 * h, k2, out=Ss), out=Ss), V, k3)
            f(add(S, mul(h, k3, out=Ss), out=Ss), V, k4)
            # y + (h / 6) (k1 + 2 (k2 + k3) + k4)
            add(k2, k3, out=acc)
            acc *= 2.0
            add(k1, acc, out=acc)
            acc += k4
            acc *= h / 6.0
            S += acc
        self._gaps_now = None
        self.time += dt

    def _per_car(self, rate: bool):
        """H @ q (or H @ q') of every car into the (N, 16) buffer: the lone car's products."""
        dot, out = self._H.dot, self._out
        for qv, o in zip(self._out_rows, out):
            dot(qv[rate], o)
        return out

    def _gaps(self) -> np.ndarray:
        """The gaps of the state now, computed once per state (a step reads them four times:
        the published gaps, the step's contact check, the loop's divergence and stop checks)."""
        g = self._gaps_now
        if g is None:
            g = self._gaps_now = np.add(self.p.delta0, self._per_car(False)).reshape(-1)
        return g

    def gaps(self) -> np.ndarray:
        return self._gaps().copy()

    def gap_rates(self) -> np.ndarray:
        return self._per_car(True).flatten()

    def currents(self) -> np.ndarray:
        return self._I.flatten()

    def min_gap(self) -> float:
        return float(self._gaps().min())

    def at_stop(self, tol: float = STOP_TOLERANCE_M) -> np.ndarray:
        return self._gaps() <= self.stop_gap + tol

    def is_finite(self) -> bool:
        return bool(np.isfinite(self._S).all())
