"""Control laws for one maglev frame (plain Python, no ROS).

A law maps the four measured gaps of frame j (and their rates) to the four
absolute coil voltages, once per control period. To add your own, subclass
:class:`ControlLaw` and implement :meth:`ControlLaw.voltages`; the ROS node
(:mod:`maglev_controller.controller_node`, which imports them as
:mod:`maglev_controller.laws`) and the core's closed-loop simulations
(:mod:`maglev_core.analysis.event`) only call ``set_load``, ``set_gains``,
``reset`` and ``voltages``.

:class:`PDLaw` is the paper's loop, Eq. (11) with the equilibrium voltage
as feedforward: V_jk = R I0,jk + kp (delta_jk - delta0) + kd d(delta_jk)/dt,
where I0,jk comes from the aerodynamic load through the model core
(Eqs. 12, 13, 6). :class:`PIDLaw` adds ki * xi_jk, xi_jk the forward-Euler
sum of the gap error (xi += T e after the output is computed), which is the
discrete integrator the sampled-data analysis of the core assumes.
"""
from __future__ import annotations

import math

import numpy as np

from maglev_core import model
from maglev_core.model import AeroLoad, Gains
from maglev_core.model.params import VehicleParams


class ControlLaw:
    """Interface of a per-frame control law."""

    #: names of the gains this law uses (for parameter declaration)
    gain_names = ()

    def __init__(self, params: VehicleParams, frame: int):
        if not 1 <= int(frame) <= params.n_frames:
            raise ValueError(f"frame must be 1..{params.n_frames}, got {frame!r}")
        self.params = params
        self.frame = int(frame)
        self.feedforward = np.zeros(params.n_magnets_per_frame)
        #: the vehicle's magnets reported out (0-based f1m1 = 0 ... f4m4 = 15): the feedforward
        #: shares their frames' loads by the reported rule of :mod:`maglev_core.model.degraded`
        self.magnets_out = ()
        self.load = AeroLoad(0.0, 0.0)
        self.set_load(self.load)

    def set_load(self, load: AeroLoad):
        """Aerodynamic load changed: recompute the equilibrium voltage R I0,jk (with magnets
        reported out, R I_jk of the degraded equilibrium's share)."""
        self.load = load
        if self.magnets_out:
            from maglev_core.model.degraded import shared_equilibrium
            nm = self.params.n_magnets_per_frame
            cur = shared_equilibrium(self.params, load, self.magnets_out).current
            self.feedforward = self.params.R * cur[(self.frame - 1) * nm:self.frame * nm]
            return
        eq = model.equilibrium(self.params, load)
        I0 = np.nan_to_num(eq.current[self.frame - 1], nan=0.0)
        self.feedforward = self.params.R * I0

    def set_magnets_out(self, magnets_out):
        """The coils reported open (0-based indices of the vehicle's 16): the feedforward shares
        their frames' loads from now on (the load as last set)."""
        self.magnets_out = tuple(sorted(int(n) for n in magnets_out))
        self.set_load(self.load)

    def set_gains(self, gains: Gains):
        raise NotImplementedError

    def reset(self):
        """Forget internal state (integrators)."""

    def voltages(self, gaps, gap_rates, dt: float) -> np.ndarray:
        """Absolute coil voltages (V) for the four magnets from gaps (m) and rates (m/s)."""
        raise NotImplementedError


class PDLaw(ControlLaw):
    """Eq. (11) with feedforward: V = R I0 + kp (delta - delta0) + kd d(delta)/dt."""

    gain_names = ("kp", "kd")

    def __init__(self, params: VehicleParams, frame: int, gains: Gains):
        super().__init__(params, frame)
        self.set_gains(gains)

    def set_gains(self, gains: Gains):
        self.gains = gains

    def voltages(self, gaps, gap_rates, dt):
        e = np.asarray(gaps, dtype=float) - self.params.delta0
        return self.feedforward + self.gains.kp * e + self.gains.kd * np.asarray(gap_rates, dtype=float)


class PIDLaw(PDLaw):
    """PD plus integral action on each magnet's gap error (forward Euler)."""

    gain_names = ("kp", "kd", "ki")

    def __init__(self, params, frame, gains):
        super().__init__(params, frame, gains)
        self.integral = np.zeros(params.n_magnets_per_frame)

    def reset(self):
        self.integral[:] = 0.0

    def voltages(self, gaps, gap_rates, dt):
        e = np.asarray(gaps, dtype=float) - self.params.delta0
        v = (self.feedforward + self.gains.kp * e
             + self.gains.kd * np.asarray(gap_rates, dtype=float) + self.gains.ki * self.integral)
        if dt > 0 and math.isfinite(dt):
            self.integral += dt * e
        return v


LAWS = {"pd": PDLaw, "pid": PIDLaw}


def make_law(kind: str, params: VehicleParams, frame: int, gains: Gains) -> ControlLaw:
    try:
        cls = LAWS[kind]
    except KeyError:
        raise ValueError(f"unknown control law {kind!r}; choose one of {', '.join(LAWS)}") from None
    return cls(params, frame, gains)
