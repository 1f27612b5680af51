"""The 36-state vehicle as a time-stepping plant (no ROS).

Two models behind one interface (``reset``, ``set_load``, ``step``, outputs):

:class:`NonlinearPlant`
    Eq. (2)-(3) mechanics with the full magnet force of Eq. (5),
    F = mu0 A N^2 I^2 / (4 delta^2), gap-dependent inductance
    L(delta) = mu0 A N^2 / (2 delta) in the coil equation
    dI/dt = (V - R I)/L(delta) + I (d delta/dt)/delta, bipolar coil current
    (``unipolar_current=True`` clips it at I >= 0), and a mechanical stop at gap 0 where the magnet locks
    onto the rail (stiff one-sided contact). Secondary springs carry their
    static preload; gravity, lift and pitching moment act as forces.
:class:`LinearPlant`
    exactly Eq. (15): x' = A x + B u at the equilibrium of the current
    aerodynamic load, advanced by the exact zero-order-hold transition over
    each step.

Both take absolute coil voltages (V) and give absolute gaps (m), gap rates
(m/s) and coil currents (A), ordered f1m1..f4m4 (frame j, magnet k).
Sign conventions are those of :mod:`maglev_core.model` (heave down).

Guideway irregularity (docs/guideway.md): :meth:`set_guideway` gives a plant a
profile r(X) (m, positive down) and :meth:`set_speed` the speed. The plant then
carries the car-body centre's position X_c along the guideway (``start_m`` at
t = 0, advanced by speed x dt each step), and magnet n sees
r_n = r(X_c + x_n), dr_n/dt = v r'(X_c + x_n), evaluated inside each step
(at every Runge-Kutta stage; linear over the step in the linear plant). The
gap is delta0 + s_n - r_n and its rate ds_n/dt - dr_n/dt: in the magnet force,
the coil's back-EMF, the mechanical stop (relative to the rail) and the
outputs. Without a guideway every number is what it was before.
"""
from __future__ import annotations

import math

import numpy as np

from maglev_core import model
from maglev_core.model import AeroLoad
from maglev_core.model.equilibrium import static_car_body_offset  # noqa: F401 (its old home)
from maglev_core.model.params import VehicleParams
from maglev_core.model.statespace import foh, guideway_input_matrix, zoh

#: A magnet whose gap is within this of the mechanical stop counts as at the stop (m): the one
#: threshold of the plant, its node, and the judging of measured gaps.
STOP_TOLERANCE_M = 2.0e-4
#: Contact stiffness of the mechanical stop per magnet (N/m) and its damping (N s/m).
STOP_STIFFNESS = 1.0e9
STOP_DAMPING = 1.0e6
#: Near the stop (gap below stop + this, m) each step is split into CONTACT_SUBSTEPS.
CONTACT_ZONE = 1.0e-3
CONTACT_SUBSTEPS = 10
#: Below this gap the force and inductance formulas use this gap (iron saturation), m.
FORCE_GAP_FLOOR = 1.0e-3


def magnet_forces(force_constant: float, current, gap, rate, stop_gap: float):
    """The magnets' forces (N, attracting), with the stop's reaction where a gap is below it:
    ``(force, effective gap, current / effective gap)`` of arrays of any shape (the effective gap
    is the gap above the stop, at least :data:`FORCE_GAP_FLOOR`). One rule for the plant and
    :class:`maglev_core.analysis.batch_loop.BatchLoop`."""
    geff = np.maximum(gap - stop_gap, FORCE_GAP_FLOOR)
    ratio = current / geff
    force = force_constant * ratio * ratio
    if gap.min() < stop_gap:
        pen = stop_gap - gap
        contact = np.where(pen > 0.0, STOP_STIFFNESS * pen - STOP_DAMPING * rate, 0.0)
        force = force - np.maximum(contact, 0.0)
    return force, geff, ratio


class NonlinearPlant:
    """Nonlinear 10-DOF vehicle with 16 coils (see module docstring).

    Parameters
    ----------
    params : VehicleParams
    substeps : RK4 substeps per :meth:`step`
    stop_gap : gap of the mechanical stop, m (0: magnet on the rail)
    """

    kind = "nonlinear"

    def __init__(self, params: VehicleParams, substeps: int = 1, stop_gap: float = 0.0,
                 unipolar_current: bool = False, voltage_limit: float | None = None,
                 current_limit: float | None = None):
        if substeps < 1:
            raise ValueError("substeps must be >= 1")
        for name, lim in (("voltage_limit", voltage_limit), ("current_limit", current_limit)):
            if lim is not None and not (math.isfinite(lim) and lim > 0):
                raise ValueError(f"{name} must be positive or None (no limit), got {lim!r}")
        self.unipolar_current = bool(unipolar_current)
        #: the chopper's limits (None: none): a coil voltage is held within +-voltage_limit, a
        #: coil current within +-current_limit (the current controller of the supply clamps it)
        self.voltage_limit = voltage_limit
        self.current_limit = current_limit
        #: the magnets at a limit during the last step (bool (16,) each)
        self.voltage_limited = np.zeros(params.n_magnets, dtype=bool)
        self.current_limited = np.zeros(params.n_magnets, dtype=bool)
        self.p = params
        self.substeps = int(substeps)
        self.stop_gap = float(stop_gap)
        st = model.structure(params)
        self._H = st.H
        self._HT = st.H.T.copy()
        self._Minv = st.M_inv
        G = st.G                   # the secondary springs' geometry, as in Eqs. (2)-(3)
        self._G = G
        self._GT = G.T.copy()
        self._preload = params.m_c * params.g / len(G)
        grav = np.zeros(model.N_DOF)
        grav[0] = params.m_c * params.g
        grav[2::2] = params.m_b * params.g
        self._gravity = grav
        self._Cf = params.force_constant
        self._inv_2Cf = 1.0 / (2.0 * params.force_constant)
        # spring forces: -G^T (P0 + k_s G q + c_s G q') = -G^T P0 - Ks q - Cs q'
        self._Ks = st.Ks
        self._Cs = st.Cs
        self._spring_preload = self._GT @ np.full(len(G), self._preload)
        self._load = AeroLoad(0.0, 0.0)
        self._ext = self._gravity.copy()
        self._y = np.zeros(2 * model.N_DOF + params.n_magnets)
        #: the open coils (a magnet out: no current, no force; its voltage goes nowhere)
        self.open_coils = np.zeros(params.n_magnets, dtype=bool)
        self._prepare()
        self.set_load(self._load)
        self.time = 0.0
        self._any_open = False
        _init_guideway(self)

    # -- set-up -----------------------------------------------------------
    def set_load(self, load: AeroLoad):
        self._load = load
        ext = self._gravity - self._spring_preload
        ext[0] -= load.lift
        ext[1] += load.moment
        self._ext = ext
        self._ext_acc = self._Minv * ext

    @property
    def load(self) -> AeroLoad:
        return self._load

    def reset(self, load: AeroLoad, displacements: dict | None = None, magnets_out=()):
        """Start at the paper's equilibrium for ``load`` plus displacements (m, rad); with
        ``magnets_out`` (0-based indices) those coils open from the start and the others at the
        reported rule's degraded equilibrium (:func:`maglev_core.model.degraded.shared_equilibrium`)."""
        self.set_load(load)
        y = np.zeros_like(self._y)
        y[0], y[1] = static_car_body_offset(self.p, load)
        self.open_coils[:] = False
        if len(magnets_out):
            from maglev_core.model.degraded import shared_equilibrium
            y[20:] = shared_equilibrium(self.p, load, magnets_out).current
            self.open_coils[list(magnets_out)] = True
        else:
            eq = model.equilibrium(self.p, load)
            y[20:] = np.nan_to_num(eq.current.reshape(-1), nan=0.0)
        for name, v in (displacements or {}).items():
            y[model.DOF_NAMES.index(name)] += float(v)
        self._y = y
        self.time = 0.0
        self._V = None
        _reset_guideway(self)

    def open_coil(self, n: int):
        """Magnet n (0-based, f1m1 = 0) is out from now on: its coil opens, its current is 0 at
        once and stays 0 (no force), whatever voltage it is given."""
        self.open_coils[int(n)] = True
        self._y[20 + int(n)] = 0.0

    # guideway (module docstring)
    def set_guideway(self, profile, start_m: float = 0.0):
        """Drive the magnets with the guideway ``profile`` (None: flat guideway)."""
        _set_guideway(self, profile, start_m)

    def set_speed(self, speed_mps: float):
        """Vehicle speed (m/s) that carries the car body along the guideway."""
        _set_speed(self, speed_mps)

    @property
    def guideway(self):
        return self._gw

    @property
    def guideway_position_m(self) -> float:
        """X_c: where the car-body centre is along the guideway (m)."""
        return self._gw_X

    def guideway_inputs(self):
        """(r_n (16,), dr_n/dt (16,)) the magnets see now (zeros without a guideway)."""
        return self._gw_r.copy(), self._gw_rd.copy()

    # -- dynamics ---------------------------------------------------------
    def _prepare(self):
        """Matrices of the packed state y = [q (10), q' (10), I (16)]."""
        n = model.N_DOF
        H2 = np.zeros((32, 2 * n))
        H2[:16, :n] = self._H
        H2[16:, n:] = self._H
        self._H2 = H2                                    # [gap fluctuation; gap rate] = H2 y[:20]
        self._Bq = -self._Minv[:, None] * np.hstack([self._Ks, self._Cs])   # (10, 20)
        self._Bf = -self._Minv[:, None] * self._HT                           # (10, 16)

    def _deriv(self, y, V, r=None, rd=None):
        """dy/dt of the packed state with the coil voltages ``V`` held.

        ``r``, ``rd``: the guideway displacement (m, positive down) and its rate under each
        magnet, or None on a flat guideway; the gap is delta0 + s - r and its rate
        ds/dt - dr/dt (the module docstring).
        """
        gr = self._H2 @ y[:20]
        gap = self.p.delta0 + gr[:16]
        rate = gr[16:]
        if r is not None:
            gap = gap - r
            rate = rate - rd
        I = y[20:]
        force, geff, ratio = magnet_forces(self._Cf, I, gap, rate, self.stop_gap)
        dy = np.empty(36)
        dy[:10] = y[10:20]
        dy[10:20] = self._ext_acc + self._Bq @ y[:20] + self._Bf @ force
        # dI/dt = (V - R I)/L(delta) + I delta'/delta, L = 2 Cf / delta
        dy[20:] = (V - self.p.R * I) * geff * self._inv_2Cf + ratio * rate
        if self._any_open:
            dy[20:][self.open_coils] = 0.0
        return dy

    def step(self, voltages, dt: float):
        """Advance by ``dt`` with the 16 coil voltages held (V)."""
        V = np.asarray(voltages, dtype=float)
        self._any_open = bool(self.open_coils.any())
        if self.voltage_limit is not None:
            lim = self.voltage_limit
            self.voltage_limited = np.abs(V) > lim
            V = np.clip(V, -lim, lim)
        self._V = V
        n = self.substeps
        if self.min_gap() < self.stop_gap + CONTACT_ZONE:
            n = max(n, CONTACT_SUBSTEPS)   # the stiff stop needs short steps
        h = dt / n
        gw = self._gw
        if gw is None:
            R = RD = (None,) * (2 * n + 1)
        else:
            v = self._gw_v
            # r, dr/dt at every half substep: stage times a, a + h/2, a + h
            R, RD = gw.series(self._gw_X + v * (0.5 * h) * np.arange(2 * n + 1), v)
        y = self._y
        f = self._deriv
        hit = None if self.current_limit is None else np.zeros(len(V), dtype=bool)
        for i in range(n):
            r0, r1, r2 = R[2 * i], R[2 * i + 1], R[2 * i + 2]
            d0, d1, d2 = RD[2 * i], RD[2 * i + 1], RD[2 * i + 2]
            k1 = f(y, V, r0, d0)
            k2 = f(y + (0.5 * h) * k1, V, r1, d1)
            k3 = f(y + (0.5 * h) * k2, V, r1, d1)
            k4 = f(y + h * k3, V, r2, d2)
            y = y + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
            if self.unipolar_current:
                np.maximum(y[20:], 0.0, out=y[20:])
            if self.current_limit is not None:
                over = np.abs(y[20:]) > self.current_limit
                hit |= over
                if over.any():
                    np.clip(y[20:], -self.current_limit, self.current_limit, out=y[20:])
        if hit is not None:
            self.current_limited = hit       # (no limit: stays the all-False array of __init__)
        self._y = y
        self.time += dt
        if gw is not None:
            self._gw_X += v * dt
            self._gw_r, self._gw_rd = R[-1], RD[-1]

    def car_body_state(self):
        """((z_c, theta_c), their rates, their accelerations), arrays of 2: what the plant node
        publishes on /maglev/car_body (m, rad; heave down, pitch front down)."""
        return self._y[0:2].copy(), self._y[10:12].copy(), self.accelerations()[0:2]

    def accelerations(self) -> np.ndarray:
        """d^2 q/dt^2 of the 10 DOFs now (m/s^2, rad/s^2), with the last voltages held
        (before the first step: the ohmic voltages R I)."""
        V = self._V if self._V is not None else self.p.R * self._y[20:]
        if self._gw is None:
            return self._deriv(self._y, V)[10:20]
        return self._deriv(self._y, V, self._gw_r, self._gw_rd)[10:20]

    # views of the packed state
    @property
    def q(self):
        return self._y[:10]

    @property
    def qd(self):
        return self._y[10:20]

    @property
    def current(self):
        return self._y[20:]

    # -- outputs ----------------------------------------------------------
    def min_gap(self) -> float:
        if self._gw is not None:
            return float(self.gaps().min())
        return self.p.delta0 + float((self._H @ self._y[:10]).min())

    def gaps(self) -> np.ndarray:
        if self._gw is not None:
            return self.p.delta0 + self._H @ self.q - self._gw_r
        return self.p.delta0 + self._H @ self.q

    def gap_rates(self) -> np.ndarray:
        if self._gw is not None:
            return self._H @ self.qd - self._gw_rd
        return self._H @ self.qd

    def currents(self) -> np.ndarray:
        return self._y[20:].copy()

    def at_stop(self, tol: float = STOP_TOLERANCE_M) -> np.ndarray:
        """Magnets whose gap is at the mechanical stop (locked onto the rail)."""
        return self.gaps() <= self.stop_gap + tol

    def is_finite(self) -> bool:
        return bool(np.isfinite(self._y).all())


class LinearPlant:
    """Exactly Eq. (15) about the equilibrium of the current load (see module docstring).

    The state is the deviation from that equilibrium; when the load changes
    the same deviation is kept and the matrices are re-linearised (whenever
    the dynamic-pressure-equivalent load moved by more than ``relin_rtol``).
    Voltages are absolute: u = V - R I0 is what enters Eq. (15).
    """

    kind = "linear"

    def __init__(self, params: VehicleParams, relin_rtol: float = 5e-4):
        self.p = params
        self.relin_rtol = float(relin_rtol)
        self.x = np.zeros(model.N_STATES)
        self.time = 0.0
        self._H = model.structure(params).H
        self._load = AeroLoad(0.0, 0.0)
        self._lin_load = None
        self._eq = None
        self._cache = {}
        self._u = np.zeros(model.N_MAGNETS)
        _init_guideway(self)

    def set_load(self, load: AeroLoad):
        self._load = load
        ref = self._lin_load
        scale = max(abs(load.lift), abs(load.moment) / self.p.L_ref, 1.0)
        if ref is None or (abs(load.lift - ref.lift) + abs(load.moment - ref.moment) / self.p.L_ref
                           > self.relin_rtol * scale):
            self._lin_load = load
            self._eq = model.equilibrium(self.p, load)
            self._cache = {}

    @property
    def load(self) -> AeroLoad:
        return self._load

    @property
    def equilibrium(self) -> model.Equilibrium:
        return self._eq

    def reset(self, load: AeroLoad, displacements: dict | None = None):
        self._lin_load = None
        self.set_load(load)
        self.x[:] = 0.0
        for name, v in (displacements or {}).items():
            self.x[2 * model.DOF_NAMES.index(name)] += float(v)
        self.time = 0.0
        self._u = np.zeros(model.N_MAGNETS)
        _reset_guideway(self)

    set_guideway = NonlinearPlant.set_guideway
    set_speed = NonlinearPlant.set_speed
    guideway = NonlinearPlant.guideway
    guideway_position_m = NonlinearPlant.guideway_position_m
    guideway_inputs = NonlinearPlant.guideway_inputs

    def _transition_gw(self, dt):
        """FOH transition with the guideway: x+ = Phi x + Gu u + G0 w0 + G1 w1, w = [r; dr/dt]."""
        key = ("gw", round(dt, 12))
        F = self._cache.get(key)
        if F is None:
            ss = model.state_space(self.p, self._eq, model.Gains(0.0, 0.0))
            Ew = guideway_input_matrix(self.p, self._eq)
            Phi, G0, G1 = foh(ss.A[:36, :36], np.hstack([ss.B[:36, 20:36], Ew]), dt)
            F = self._cache[key] = (Phi, G0[:, :16], G0[:, 16:] - G1[:, 16:], G1[:, 16:], ss.A[:36, :36],
                                    ss.B[:36, 20:36], Ew)
        return F

    def _transition(self, dt):
        key = round(dt, 12)
        F = self._cache.get(key)
        if F is None:
            ss = model.state_space(self.p, self._eq, model.Gains(0.0, 0.0))
            Phi, Gam = zoh(ss.A, ss.B[:, 20:36], dt)
            F = self._cache[key] = (Phi, Gam)
        return F

    def step(self, voltages, dt: float):
        eq = self._eq
        I0 = np.nan_to_num(eq.current.reshape(-1), nan=0.0)
        u = np.asarray(voltages, dtype=float) - self.p.R * I0
        self._u = u
        if self._gw is not None:
            Phi, Gu, G0, G1 = self._transition_gw(dt)[:4]
            v = self._gw_v
            w0 = np.concatenate([self._gw_r, self._gw_rd])
            r1, rd1 = self._gw.at(self._gw_X + v * dt, v)
            self.x = Phi @ self.x + Gu @ u + G0 @ w0 + G1 @ np.concatenate([r1, rd1])
            self.time += dt
            self._gw_X += v * dt
            self._gw_r, self._gw_rd = r1, rd1
            return
        Phi, Gam = self._transition(dt)
        self.x = Phi @ self.x + Gam @ u
        self.time += dt

    def car_body_state(self):
        """((z_c, theta_c), rates, accelerations) as deviations from the equilibrium (see
        :meth:`NonlinearPlant.car_body_state`)."""
        return self.x[[0, 2]].copy(), self.x[[1, 3]].copy(), self.accelerations()[0:2]

    def accelerations(self) -> np.ndarray:
        """d^2 q/dt^2 of the 10 DOFs now (deviation from the equilibrium), last voltages held."""
        mats = self._cache.get("acc")
        if mats is None:
            ss = model.state_space(self.p, self._eq, model.Gains(0.0, 0.0))
            mats = self._cache["acc"] = (ss.A[1:20:2, :36].copy(), ss.B[1:20:2, 20:36].copy(),
                                         guideway_input_matrix(self.p, self._eq)[1:20:2])
        A, B, Ew = mats
        acc = A @ self.x + B @ self._u
        if self._gw is not None:
            acc = acc + Ew @ np.concatenate([self._gw_r, self._gw_rd])
        return acc

    def gaps(self) -> np.ndarray:
        if self._gw is not None:
            return self.p.delta0 + self._H @ self.x[0:20:2] - self._gw_r
        return self.p.delta0 + self._H @ self.x[0:20:2]

    def gap_rates(self) -> np.ndarray:
        if self._gw is not None:
            return self._H @ self.x[1:20:2] - self._gw_rd
        return self._H @ self.x[1:20:2]

    def currents(self) -> np.ndarray:
        return np.nan_to_num(self._eq.current.reshape(-1), nan=0.0) + self.x[20:36]

    def min_gap(self) -> float:
        return float(self.gaps().min())

    def at_stop(self, tol: float = STOP_TOLERANCE_M) -> np.ndarray:
        return self.gaps() <= tol

    def is_finite(self) -> bool:
        return bool(np.all(np.isfinite(self.x)))


# guideway state shared by both plants ------------------------------------
def _init_guideway(plant):
    plant._gw = None
    plant._gw_start = 0.0
    plant._gw_X = 0.0
    plant._gw_v = 0.0
    plant._gw_r = np.zeros(model.N_MAGNETS)
    plant._gw_rd = np.zeros(model.N_MAGNETS)
    plant._V = None


def _set_guideway(plant, profile, start_m):
    from maglev_core.ride.guideway import GuidewayInput
    plant._gw = None if profile is None else GuidewayInput(profile, plant.p, start_m)
    plant._gw_start = float(start_m)
    _reset_guideway(plant)


def _reset_guideway(plant):
    plant._gw_X = plant._gw_start
    if plant._gw is None:
        plant._gw_r = np.zeros(model.N_MAGNETS)
        plant._gw_rd = np.zeros(model.N_MAGNETS)
    else:
        plant._gw_r, plant._gw_rd = plant._gw.at(plant._gw_X, plant._gw_v)


def _set_speed(plant, speed_mps):
    v = float(speed_mps)
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"speed must be finite and >= 0 m/s, got {speed_mps!r}")
    plant._gw_v = v
    if plant._gw is not None:
        plant._gw_r, plant._gw_rd = plant._gw.at(plant._gw_X, v)


def make_plant(params: VehicleParams, kind: str, **options):
    """``nonlinear`` (default in scenarios) or ``linear``."""
    if kind == "nonlinear":
        return NonlinearPlant(params, **options)
    if kind == "linear":
        return LinearPlant(params, **{k: v for k, v in options.items() if k == "relin_rtol"})
    raise ValueError(f"plant model must be 'nonlinear' or 'linear', got {kind!r}")
