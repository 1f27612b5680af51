"""Eigen-analysis and critical speed of a train of cars (:mod:`maglev_core.model.train`).

Every car's load is proportional to the dynamic pressure, so, as for one car, the train has one
critical speed along its load direction. The search:

* magnet lock (Eq. 14) per car, from its effective load (aero plus couplers): the speed at which
  one of its magnets loses its load, decided from the force;
* the first eigenvalue crossing (continuous: Re = 0; sampled: |z| = 1) on a grid of speeds up to
  the first magnet lock (or ``max_speed_kmh``), refined by Brent's method to ``tol_kmh``.

A train of one car is the lone vehicle: :func:`train_critical_speed` hands it to
:class:`maglev_core.analysis.search.CriticalSpeedSolver`, so its numbers are today's, bit for bit.
The failure names its mode, the car and the frame whose gaps move most in the crossing
eigenvector, and its frequency.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maglev_core import model
from maglev_core.model import KMH
from maglev_core.model.params import VehicleParams
from maglev_core.model.train import REDUCED_CAR_STATES, ReducedTrainBuilder, Train, car_gains, dominant_car_frame
from maglev_core.modes import MAGNET_LOCK, STABLE

from maglev_core.analysis.bracket import brent, refine_bumps
from maglev_core.analysis.eigen import DEFAULT_MAX_SPEED_KMH, check_delay, classify_eigenvalue

#: speeds of the first scan for a crossing, evenly up to the search's top speed
SCAN_POINTS = 16
#: the crossing speed is refined to this (km/h)
TOL_KMH = 0.01


@dataclass(frozen=True)
class TrainCriticalSpeed:
    """The train's first failure.

    critical_speed_kmh : None when stable up to ``max_speed_kmh``
    mode : dynamic_instability | static_instability | magnet_lock | stable
    car, frame : 1-based, the car and frame whose gaps move most in the crossing eigenvector (of
        the first car to lock, and its frame, for magnet lock)
    frequency_hz : of the crossing eigenvalue (0 for a real one, None for magnet lock)
    magnet_lock_speeds_kmh : per car (None: never)
    """

    n_cars: int
    critical_speed_kmh: float | None
    mode: str
    car: int | None
    frame: int | None
    frequency_hz: float | None
    eigenvalue: complex | None
    magnet_lock_speeds_kmh: tuple
    locked_magnet: str | None
    control_rate_hz: float | None
    delay_samples: int
    max_speed_kmh: float
    cars: tuple
    coupler_stiffness: float
    coupler_damping: float

    def to_dict(self) -> dict:
        return {"n_cars": self.n_cars, "cars": [{"cl": a, "cth": b} for a, b in self.cars],
                "coupler_stiffness": self.coupler_stiffness, "coupler_damping": self.coupler_damping,
                "critical_speed_kmh": self.critical_speed_kmh, "mode": self.mode, "car": self.car,
                "frame": self.frame, "frequency_hz": self.frequency_hz,
                "eigenvalue": None if self.eigenvalue is None else
                {"real": float(self.eigenvalue.real), "imag": float(self.eigenvalue.imag)},
                "magnet_lock_speeds_kmh": list(self.magnet_lock_speeds_kmh),
                "locked_magnet": self.locked_magnet, "control_rate_hz": self.control_rate_hz,
                "delay_samples": self.delay_samples, "max_speed_kmh": self.max_speed_kmh}


class TrainLoop:
    """The train's reduced loop (:func:`maglev_core.model.train.reduced_train`: no structural
    modes) at any speed of one train, gains and loop: the continuous matrix, or the sampled
    transition matrix. What no speed changes is computed once (:class:`ReducedTrainBuilder`), so
    one object serves a search, or an online monitor along a ramp (:meth:`operating_point`).

    Parameters
    ----------
    params : VehicleParams
    train : Train
    gains : Gains or LoopGains, one for every frame, or one per car (:func:`car_gains`)
    control_rate_hz : float or None
        None: the continuous loop.
    delay_samples : int
    """

    def __init__(self, params, train, gains, control_rate_hz=None, delay_samples: int = 0):
        rate = float(control_rate_hz) if control_rate_hz else None
        delay = check_delay(delay_samples, None if rate is None else 1.0 / rate)
        gains = car_gains(gains, train.n_cars)
        self.params, self.train, self.rate, self.delay = params, train, rate, delay
        self.build = ReducedTrainBuilder(params, train, gains)          # what no speed changes, once
        self.offsets = REDUCED_CAR_STATES * np.arange(train.n_cars)   # each car's q in the state

    def matrix(self, speed_kmh):
        red = self.build(speed_kmh * KMH)
        return red.sampled(1.0 / self.rate, self.delay) if self.rate else red.continuous()

    def margin(self, speed_kmh) -> float:
        """> 0 unstable: the largest real part (continuous) or max |z| - 1 (sampled)."""
        ev = np.linalg.eigvals(self.matrix(speed_kmh))
        return float(np.max(np.abs(ev)) - 1.0) if self.rate else float(np.max(ev.real))

    def crossing(self, speed_kmh):
        """(s-plane eigenvalue, car, frame) of the least stable mode at a speed."""
        ev, V = np.linalg.eig(self.matrix(speed_kmh))
        if self.rate:
            i = int(np.argmax(np.abs(ev)))
            with np.errstate(divide="ignore"):
                lam = complex(np.log(complex(ev[i])) * self.rate)
        else:
            i = int(np.argmax(ev.real))
            lam = complex(ev[i])
        car, frame = dominant_car_frame(V[:, i], self.params, self.offsets)
        return complex(lam.real, abs(lam.imag)), car, frame

    def operating_point(self, speed_kmh) -> "TrainOperatingPoint":
        """The loop's eigenvalues at a speed and its least stable mode: one matrix, one
        eigen-decomposition (the search's test: the largest real part, or max |z| - 1, above 0)."""
        speed_kmh = float(speed_kmh)
        z, V = np.linalg.eig(self.matrix(speed_kmh))
        if self.rate:
            i = int(np.argmax(np.abs(z)))
            margin = float(np.abs(z[i]) - 1.0)
            with np.errstate(divide="ignore"):
                ev = np.log(z.astype(complex)) * self.rate
        else:
            i = int(np.argmax(z.real))
            margin = float(z[i].real)
            ev = z.astype(complex)
        lam = complex(ev[i].real, abs(ev[i].imag))
        car, frame = dominant_car_frame(V[:, i], self.params, self.offsets)
        mode = classify_eigenvalue(lam) if margin > 0 else STABLE
        return TrainOperatingPoint(speed_kmh, ev, lam, mode, car, frame)


def _lock_speeds(params: VehicleParams, train: Train):
    """Per car: (speed km/h or None, locked magnet) from its effective coefficients (Eq. 14)."""
    out = []
    for a, b in train.effective_coefficients(params):
        s = math.hypot(a, b)
        if s == 0:
            out.append((None, None))
            continue
        q, mag = model.magnet_lock_pressure(params, a / s, b / s)
        if math.isinf(q):
            out.append((None, None))
        else:
            out.append((model.speed_from_dynamic_pressure(params, q / s) / KMH, f"f{mag[0]}m{mag[1]}"))
    return out


def train_critical_speed(params: VehicleParams, train: Train, gains, control_rate_hz=None,
                         delay_samples: int = 0, max_speed_kmh: float = DEFAULT_MAX_SPEED_KMH,
                         tol_kmh: float = TOL_KMH) -> TrainCriticalSpeed:
    """The train's critical speed (see the module docstring)."""
    rate = float(control_rate_hz) if control_rate_hz else None
    dly = check_delay(delay_samples, None if rate is None else 1.0 / rate)
    gl = car_gains(gains, train.n_cars)
    base = dict(n_cars=train.n_cars, control_rate_hz=rate, delay_samples=dly, max_speed_kmh=max_speed_kmh,
                cars=train.cars, coupler_stiffness=train.coupler_stiffness,
                coupler_damping=train.coupler_damping)
    if train.n_cars == 1:
        from maglev_core.analysis.search import CriticalSpeedSolver
        (cl, cth), = train.cars
        r = CriticalSpeedSolver(params, max_speed_kmh=max_speed_kmh).critical_speed(cl, cth, gl[0], rate, dly)
        frame = None
        if r.eigenvalue is not None and r.critical_speed_kmh is not None:
            # the frame of the least stable mode just past the crossing
            frame = TrainLoop(params, train, gl, rate, dly).crossing(r.critical_speed_kmh + 2 * tol_kmh)[2]
        elif r.locked_magnet:
            frame = int(r.locked_magnet[1])
        return TrainCriticalSpeed(
            critical_speed_kmh=r.critical_speed_kmh, mode=r.mode, car=1 if r.mode != STABLE else None,
            frame=frame, frequency_hz=None if r.eigenvalue is None else r.eigenvalue.frequency_hz,
            eigenvalue=None if r.eigenvalue is None else complex(r.eigenvalue.value.real,
                                                                 abs(r.eigenvalue.value.imag)),
            magnet_lock_speeds_kmh=(r.magnet_lock_speed_kmh,), locked_magnet=r.locked_magnet, **base)
    locks = _lock_speeds(params, train)
    lock_v = [v for v, _ in locks if v is not None]
    v_lock = min(lock_v) if lock_v else None
    top = min(max_speed_kmh, v_lock) if v_lock is not None else max_speed_kmh
    loop = TrainLoop(params, train, gl, rate, dly)
    f = loop.margin
    found = None
    f0 = f(0.0)
    if f0 > 0:
        found = 0.0
    else:
        rs, fs = [0.0], [f0]
        bracket = None
        for v in np.linspace(top / SCAN_POINTS, top, SCAN_POINTS):
            fv = f(float(v))
            if fv > 0:
                bracket = (rs[-1], float(v), fs[-1], fv)
                break
            rs.append(float(v))
            fs.append(fv)
        if bracket is None:
            bracket = refine_bumps(f, rs, fs)     # a window of instability between two samples
        if bracket is not None:
            found = brent(f, *bracket, tol_kmh)
    locks_kmh = tuple(v for v, _ in locks)
    if found is None and v_lock is None:
        return TrainCriticalSpeed(critical_speed_kmh=None, mode=STABLE, car=None, frame=None, frequency_hz=None,
                                  eigenvalue=None, magnet_lock_speeds_kmh=locks_kmh, locked_magnet=None, **base)
    if found is None or (v_lock is not None and v_lock <= found):
        i = int(np.argmin([math.inf if v is None else v for v, _ in locks]))
        mag = locks[i][1]
        return TrainCriticalSpeed(critical_speed_kmh=v_lock, mode=MAGNET_LOCK, car=i + 1, frame=int(mag[1]),
                                  frequency_hz=None, eigenvalue=None, magnet_lock_speeds_kmh=locks_kmh,
                                  locked_magnet=mag, **base)
    # the crossing eigenvalue just past the crossing
    ev, car, frame = loop.crossing(found + 2 * tol_kmh if found > 0 else 0.0)
    return TrainCriticalSpeed(critical_speed_kmh=found, mode=classify_eigenvalue(ev), car=car, frame=frame,
                              frequency_hz=abs(ev.imag) / (2 * math.pi), eigenvalue=ev,
                              magnet_lock_speeds_kmh=locks_kmh, locked_magnet=None, **base)


def magnet_names(params: VehicleParams, n_cars: int) -> tuple:
    """``f{j}m{k}`` of every magnet, ``car{i}/f{j}m{k}`` for a train of more than one car."""
    names = params.magnet_names()
    if n_cars == 1:
        return tuple(names)
    return tuple(f"car{i}/{n}" for i in range(1, n_cars + 1) for n in names)


def train_response(params: VehicleParams, train: Train, speed_kmh: float, gains, duration_s: float,
                   dt: float = 1e-3, control_rate_hz=None, delay_samples: int = 0, car: int = 1,
                   initial: dict | None = None):
    """The train's closed-loop response (the full linear model) to an initial displacement of
    car ``car`` (default the paper's z_b1 = 0.1 mm), as a
    :class:`maglev_core.analysis.response.TimeResponse` with a column per magnet of every car
    (``car{i}/f{j}m{k}``). Continuous: exact over ``dt``; sampled: one step per control period
    (zero-order hold, delay, forward-Euler integrals)."""
    from scipy.linalg import expm
    from maglev_core.analysis.response import TimeResponse
    from maglev_core.model.params import DOF_NAMES, N_DOF, N_STATES
    from maglev_core.model.train import sampled_closed_loop, train_system
    if duration_s <= 0 or dt <= 0:
        raise ValueError("duration_s and dt must be positive")
    if not 1 <= int(car) <= train.n_cars:
        raise ValueError(f"car: expected 1..{train.n_cars}, got {car!r}")
    sysm = train_system(params, train, speed_kmh * KMH, gains)
    for i, eq in enumerate(sysm.equilibria, 1):
        if eq.locked:
            j, k = eq.weakest_magnet
            raise ValueError(f"car {i}: magnet f{j}m{k} has no equilibrium force at {speed_kmh} km/h "
                             "(Eq. 14 violated): no linearisation exists")
    rate = float(control_rate_hz) if control_rate_hz else None
    if rate is None:
        check_delay(delay_samples, None)
        F, step = expm(sysm.A_cl * dt), dt
    else:
        F, step = sampled_closed_loop(sysm, 1.0 / rate, check_delay(delay_samples, 1.0 / rate)), 1.0 / rate
    x = np.zeros(F.shape[0])
    for name, value in (initial if initial is not None else {"z_b1": 1e-4}).items():
        if name not in DOF_NAMES:
            raise ValueError(f"unknown degree of freedom {name!r}; choose from {', '.join(DOF_NAMES)}")
        x[N_STATES * (int(car) - 1) + 2 * DOF_NAMES.index(name)] = float(value)
    steps = int(round(duration_s / step))
    X = np.empty((steps + 1, F.shape[0]))
    X[0] = x
    for i in range(steps):
        X[i + 1] = F @ X[i]
    H = model.structure(params).H
    n = train.n_cars
    gap = np.hstack([X[:, N_STATES * i + 2 * np.arange(N_DOF)] @ H.T for i in range(n)])
    cur = np.hstack([X[:, N_STATES * i + 20:N_STATES * i + 36] for i in range(n)])
    (cl, cth) = train.cars[0]
    return TimeResponse(t=np.arange(steps + 1) * step, gap=gap, current=cur, names=magnet_names(params, n),
                        speed_kmh=float(speed_kmh), cl=cl, cth=cth, gains=gains, control_rate_hz=rate,
                        delay_samples=int(delay_samples))


@dataclass(frozen=True)
class TrainOperatingPoint:
    """The train's loop at one speed (the online monitor's view of the loop that runs).

    eigenvalues : s-plane (continuous equivalents log(z)/T of a sampled loop), of the reduced
        loop (no structural modes)
    critical : the least stable one (imaginary part >= 0)
    failure_mode : dynamic_instability | static_instability | stable (the search's test: the
        largest real part, or max |z| - 1, above 0)
    car, frame : 1-based, whose gaps move most in the least stable mode
    """

    speed_kmh: float
    eigenvalues: np.ndarray
    critical: complex
    failure_mode: str
    car: int
    frame: int


def train_operating_point(params: VehicleParams, train: Train, gains, speed_kmh: float,
                          control_rate_hz=None, delay_samples: int = 0) -> TrainOperatingPoint:
    """The eigenvalues of the train's loop at ``speed_kmh`` and its least stable mode, with the
    search's own loop and test (:func:`train_critical_speed` crosses where this turns unstable)."""
    return TrainLoop(params, train, gains, control_rate_hz, delay_samples).operating_point(speed_kmh)
