"""Online stability monitor of a train of cars (plain Python, no ROS).

:class:`TrainStabilityMonitor` is :class:`maglev_monitor.monitor_core.StabilityMonitor` for N cars
(docs/train.md): it knows each car's aero load, the train's speed, every car's declared gains,
the control period and delay. At the operating point it checks every car for magnet lock (its
load plus what the couplers exert at the train's equilibrium, Eq. 14) and computes the eigenvalues
of the train's reduced loop (:meth:`maglev_core.analysis.train.TrainLoop.operating_point`); it
predicts the train's critical speed along the current load direction
(:func:`maglev_core.analysis.train.train_critical_speed`, cached while the cars' coefficients,
gains and loop stay the same: along a speed ramp they do). The failure carries the car (and
frame) whose motion dominates the least stable mode, or the car that locks. The measured window
is judged over all 16 N gaps; a measured failure names the car whose gaps moved most.
"""
from __future__ import annotations

import math

import numpy as np

from maglev_core import model
from maglev_core.analysis.train import TrainLoop, magnet_names, train_critical_speed
from maglev_core.model import AeroLoad, simplify_gains
from maglev_core.model.params import VehicleParams
from maglev_core.model.train import train_from
from maglev_core.model.train import static_train
from maglev_core.modes import MAGNET_LOCK, STABLE
from maglev_monitor.monitor_core import StabilityMonitor

#: the cars' coefficients are rounded to this many significant digits for the prediction's cache
#: (the load over the dynamic pressure carries rounding noise along a ramp)
COEFFICIENT_DIGITS = 9


class TrainStabilityMonitor(StabilityMonitor):
    """See module docstring. ``n_cars`` >= 2; the other parameters as the one-car monitor's."""

    def __init__(self, params: VehicleParams, control_rate_hz: float | None, n_cars: int, **options):
        super().__init__(params, control_rate_hz, **options)
        self.state.past_status = "not computed: a train (the nonlinear table covers one car)"
        self.n_cars = int(n_cars)
        self.loads = [AeroLoad(0.0, 0.0)] * self.n_cars
        self._names = list(magnet_names(params, self.n_cars))
        self._kept_for = self._loops_value = self._prediction = None

    @property
    def magnet_names(self) -> list:
        return self._names

    # ---- inputs -----------------------------------------------------------
    def set_loop(self, gains, control_rate_hz, delay_samples: int = 0):
        """As the one-car monitor's, ``gains`` one per car (Gains or LoopGains; None: none
        declared)."""
        if gains is not None:
            if len(gains) != self.n_cars:
                raise ValueError(f"{len(gains)} cars' gains for a train of {self.n_cars} cars")
            gains = tuple(simplify_gains(g) for g in gains)
        rate = float(control_rate_hz) if control_rate_hz else None
        d = 0 if rate is None else int(delay_samples or 0)
        if (gains, rate, d) != (self.gains, self.control_rate_hz, self.delay_samples):
            self.gains, self.control_rate_hz, self.delay_samples = gains, rate, d
            self.control_period = None if rate is None else 1.0 / rate
            self._dirty = True
            self._last_update_t = -math.inf

    def set_loads(self, loads):
        loads = list(loads)
        if len(loads) != self.n_cars:
            raise ValueError(f"{len(loads)} loads for a train of {self.n_cars} cars")
        if loads != self.loads:
            self.loads = loads
            self.load = loads[0]
            self._dirty = True

    # ---- the model ----------------------------------------------------------
    def coefficients(self) -> list:
        """Each car's (C_L, C_theta) of its load at the current speed ((0, 0) at rest)."""
        q = model.dynamic_pressure(self.params, self.speed_mps)
        p = self.params
        if q <= 0:
            return [(0.0, 0.0)] * self.n_cars
        return [(ld.lift / (q * p.A_v), ld.moment / (q * p.A_v * p.L_ref)) for ld in self.loads]

    def update_model(self, t: float) -> bool:
        if not self._update_due(t):
            return False
        s = self.state
        v_kmh = self.speed_mps * 3.6
        cars = self.coefficients()
        train = train_from(self.params, cars)
        _, eff = static_train(self.params, train, self.loads)
        locked = [i + 1 for i, ld in enumerate(eff) if model.equilibrium(self.params, ld).locked]
        s.failure_car = s.failure_frame = None
        if locked:
            s.failure_mode = MAGNET_LOCK
            s.failure_car = locked[0]
            s.largest_real_part = s.critical_frequency_hz = None
            s.eigenvalues = np.zeros(0, complex)
            self._first(MAGNET_LOCK, t, v_kmh, "model", car=locked[0])
        elif self.gains is not None:
            loop, loop_c = self._loops(cars)
            op = loop.operating_point(v_kmh)
            s.eigenvalues = op.eigenvalues
            s.largest_real_part = op.critical.real
            s.critical_frequency_hz = abs(op.critical.imag) / (2 * math.pi)
            s.failure_mode = op.failure_mode if op.failure_mode != STABLE else None
            if s.failure_mode:
                s.failure_car, s.failure_frame = op.car, op.frame
                self._first(s.failure_mode, t, v_kmh, "model", car=op.car)
            # the continuous loop's largest real part: eigenvalues only
            s.continuous_largest_real_part = (loop_c.margin(v_kmh) if self.control_rate_hz
                                              else s.largest_real_part)
        else:
            s.failure_mode = None
            s.eigenvalues = np.zeros(0, complex)
            s.largest_real_part = s.critical_frequency_hz = None
        if self.gains is not None and self.speed_mps > 0:
            r, rc = self._predict(cars)
            s.continuous_critical_speed_kmh = rc.critical_speed_kmh
            s.predicted_critical_speed_kmh = r.critical_speed_kmh
            s.predicted_mode = r.mode
            s.predicted_car, s.predicted_frame = r.car, r.frame
            s.margin_kmh = None if r.critical_speed_kmh is None else r.critical_speed_kmh - v_kmh
        else:
            s.predicted_critical_speed_kmh = s.predicted_mode = s.margin_kmh = None
            s.continuous_critical_speed_kmh = s.predicted_car = s.predicted_frame = None
        self._summarize()
        return True

    def _same_train(self, cars):
        """Forget what was kept for other coefficients (rounded: the load over the dynamic
        pressure carries rounding noise along a ramp), gains or loop."""
        key = (tuple(float(f"{c:.{COEFFICIENT_DIGITS}g}") for car in cars for c in car), self.gains,
               self.control_rate_hz, self.delay_samples)
        if key != self._kept_for:
            self._kept_for, self._loops_value, self._prediction = key, None, None

    def _loops(self, cars):
        """The train's loop (as it runs) and its continuous one, kept while the cars' coefficients,
        the gains and the loop stay (along a ramp: what no speed changes is built once)."""
        self._same_train(cars)
        if self._loops_value is None:
            train = train_from(self.params, cars)
            self._loops_value = (TrainLoop(self.params, train, self.gains, self.control_rate_hz,
                                           self.delay_samples),
                                 TrainLoop(self.params, train, self.gains, None))
        return self._loops_value

    def _predict(self, cars):
        """The train's critical speed along the current load direction (as it runs, continuous),
        kept as the loops are."""
        self._same_train(cars)
        if self._prediction is None:
            train = train_from(self.params, cars)
            self._prediction = (train_critical_speed(self.params, train, self.gains, self.control_rate_hz,
                                                     self.delay_samples),
                                train_critical_speed(self.params, train, self.gains, None))
        return self._prediction

    # ---- the measurement ----------------------------------------------------
    def measured_car(self) -> int | None:
        """The car whose gaps moved most in the window (1-based), None without samples."""
        if not self._buf_g:
            return None
        dev = np.abs(np.array(self._buf_g) - self.params.delta0).max(axis=0)
        return int(np.argmax(dev.reshape(self.n_cars, -1).max(axis=1))) + 1
