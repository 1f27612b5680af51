"""A train of N cars: each the 36-state vehicle of Eq. (15) with its own aerodynamic load (Eq. 4),
adjacent car bodies joined by a vertical coupler.

Geometry and signs (those of the single car): x is measured forward from each car body's
centre, car 1 leads; heave z is positive downward, pitch theta positive with the front down, so
a point x of car body i moves down by z_i + x theta_i. The coupler between car i and car i + 1
is a spring k and a damper c between the point x = -e of car i (its rear) and x = +e of car
i + 1 (its front): its extension is

    delta_i = (z_i - e theta_i) - (z_(i+1) + e theta_(i+1)) = g_i . q,
    g_i = [1, -e, -1, -e] on (z_i, theta_i, z_(i+1), theta_(i+1)),

and it adds k g g^T to the stiffness and c g g^T to the damping of the car bodies' degrees of
freedom. k = c = 0 gives independent cars.

The equilibrium of a train: the controllers' feedforward holds every gap at delta_0, so the
frames sit where they do on a lone car; the car bodies settle on their secondary springs under
their aero loads and the coupler. Solving that static problem gives each coupler's static
force, which acts on the car bodies like an extra lift and pitching moment: every car is
linearised at Eqs. (6), (12)-(13) with its *effective* load. All of it is linear in the dynamic
pressure, so each car's effective load is Eq. (4) with effective coefficients
(:meth:`Train.effective_coefficients`), and a load on car 3 alone reaches cars 1 and 2 only
through the couplers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from maglev_core.errors import ParameterError
from maglev_core.model.equilibrium import (AeroLoad, aero_load, equilibrium, equilibrium_forces,
                                          linearisation_constants)
from maglev_core.model.gains import simplify_gains
from maglev_core.model.params import N_DOF, N_MAGNETS, N_STATES, VehicleParams
from maglev_core.model.statespace import reduced_feedback, reduced_open_loop, state_space, structure

#: the state-space index of the car body's heave and pitch positions (Eq. 16: q_d at 2 d)
_BODY_POS = (0, 2)
_BODY_VEL = (1, 3)


@dataclass(frozen=True)
class Train:
    """N cars with their coefficients (C_L, C_theta), car 1 leading, and their couplers.

    ``coupler_stiffness`` (N/m), ``coupler_damping`` (N s/m), ``coupler_offset`` e (m): the
    vehicle file's ``train`` section gives the defaults (:func:`train_from`)."""

    cars: tuple
    coupler_stiffness: float
    coupler_damping: float
    coupler_offset: float

    def __post_init__(self):
        if not self.cars:
            raise ParameterError("a train needs at least one car")
        for i, c in enumerate(self.cars, 1):
            if len(c) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in c):
                raise ParameterError(f"car {i}: expected (C_L, C_theta), two finite numbers, got {c!r}")
        for name in ("coupler_stiffness", "coupler_damping"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"{name}: expected a finite number >= 0, got {v!r}")
        if not (math.isfinite(self.coupler_offset) and self.coupler_offset > 0):
            raise ParameterError(f"coupler_offset: expected a length > 0 m, got {self.coupler_offset!r}")

    @property
    def n_cars(self) -> int:
        return len(self.cars)

    def coupler_vectors(self) -> np.ndarray:
        """(N - 1, 2N): row i is g_i over the car bodies' (z_1, theta_1, ..., z_N, theta_N)."""
        n, e = self.n_cars, self.coupler_offset
        G = np.zeros((max(n - 1, 0), 2 * n))
        for i in range(n - 1):
            G[i, 2 * i:2 * i + 4] = (1.0, -e, -1.0, -e)
        return G

    def coupler_matrices(self):
        """``(K_c, C_c)`` (2N, 2N) on the car bodies' degrees of freedom."""
        G = self.coupler_vectors()
        return self.coupler_stiffness * G.T @ G, self.coupler_damping * G.T @ G

    def effective_coefficients(self, params: VehicleParams) -> np.ndarray:
        """(N, 2): the (C_L, C_theta) whose Eq. (4) load equals each car's aero load plus what the
        couplers exert on its body at equilibrium (see the module docstring)."""
        cl = np.array([c[0] for c in self.cars], float)
        cth = np.array([c[1] for c in self.cars], float)
        if self.n_cars == 1 or self.coupler_stiffness == 0.0:
            return np.column_stack([cl, cth])
        fc = -self.coupler_matrices()[0] @ self.body_positions(params)   # what the couplers exert
        return np.column_stack([cl - fc[0::2] / params.A_v, cth + fc[1::2] / (params.A_v * params.L_ref)])

    def body_positions(self, params: VehicleParams, dynamic_pressure: float = 1.0) -> np.ndarray:
        """(2N,): the car bodies' static (z_i, theta_i) (m, rad; down and front-down +) under the
        cars' aero loads at ``dynamic_pressure`` (Pa), their secondary springs (frames at the
        nominal gap) and the couplers."""
        n = self.n_cars
        f = np.empty(2 * n)            # generalised forces on (z_i, theta_i), down and front-down +
        f[0::2] = [-c[0] * params.A_v * dynamic_pressure for c in self.cars]
        f[1::2] = [c[1] * params.A_v * params.L_ref * dynamic_pressure for c in self.cars]
        return self.static_bodies(params, f)

    def static_bodies(self, params: VehicleParams, forces) -> np.ndarray:
        """(2N,): the car bodies' static (z_i, theta_i) under generalised forces ``forces`` (2N,;
        down and front-down +) on them, their secondary springs (frames at the nominal gap) and
        the couplers: the one static solve of the train."""
        return np.linalg.solve(_static_matrices(params, self)[0], forces)

    def coupler_terms(self, params: VehicleParams, offsets, pos, vel) -> tuple:
        """The couplers' forces in a loop matrix: ``((index, value), (index, value))``, the
        stiffness and the damping terms, each ``value`` to subtract from ``A[index]``. Car i's
        state starts at ``offsets[i]``, its body's (z, theta) at ``pos`` and their rates at
        ``vel`` from there. Independent of the speed: a search computes them once."""
        Kc, Cc = self.coupler_matrices()
        p = np.array([o + k for o in offsets for k in pos])
        v = np.array([o + k for o in offsets for k in vel])
        minv = np.tile(structure(params).M_inv[:2], self.n_cars)[:, None]
        return (np.ix_(v, p), minv * Kc), (np.ix_(v, v), minv * Cc)

    def add_couplers(self, A: np.ndarray, params: VehicleParams, offsets, pos, vel):
        """Add the couplers' forces (:meth:`coupler_terms`) to a loop matrix ``A`` in place."""
        for index, value in self.coupler_terms(params, offsets, pos, vel):
            A[index] -= value

    def loads(self, params: VehicleParams, speed_mps: float) -> list:
        """Each car's effective load (AeroLoad) at a speed."""
        return [aero_load(params, speed_mps, float(a), float(b)) for a, b in self.effective_coefficients(params)]


@lru_cache(maxsize=16)
def _static_matrices(params: VehicleParams, train: Train) -> tuple:
    """``(K, K_c)``, read-only: the car bodies' static stiffness (secondary springs and
    couplers) and the couplers' alone, (2N, 2N). A frame controller of a train solves the static
    problem at every new load (100 a second per car): built once, not each time."""
    kc = train.coupler_matrices()[0]
    K = np.kron(np.eye(train.n_cars), structure(params).Ks[:2, :2]) + kc
    K.flags.writeable = False
    kc.flags.writeable = False
    return K, kc


def static_train(params: VehicleParams, train: Train, loads) -> tuple:
    """``(body, effective_loads)`` of a train at rest under each car's real load ``loads``
    (AeroLoad, car 1 first): the car bodies' static (z_i, theta_i) (2N,; m, rad, down and
    front-down +) where the secondary springs and the couplers balance the loads
    (:meth:`Train.static_bodies`), and each car's load plus what the couplers exert on its body
    there: the load its magnets carry at the train's equilibrium (what the loop is linearised
    about, and what a frame controller's feedforward R I0 must hold)."""
    loads = list(loads)
    n = train.n_cars
    if len(loads) != n:
        raise ValueError(f"{len(loads)} loads for a train of {n} cars")
    f = np.empty(2 * n)                # generalised forces on (z_i, theta_i), down and front-down +
    f[0::2] = [-ld.lift for ld in loads]
    f[1::2] = [ld.moment for ld in loads]
    body = train.static_bodies(params, f)
    fc = -_static_matrices(params, train)[1] @ body   # what the couplers exert on each body
    return body, [AeroLoad(ld.lift - fc[2 * i], ld.moment + fc[2 * i + 1]) for i, ld in enumerate(loads)]


def train_from(params: VehicleParams, cars, coupler_stiffness=None, coupler_damping=None) -> Train:
    """A :class:`Train` of ``cars`` [(C_L, C_theta), ...] with the vehicle file's couplers
    (``coupler_stiffness`` / ``coupler_damping`` given here override them)."""
    return Train(tuple((float(a), float(b)) for a, b in cars),
                 float(params.coupler_stiffness if coupler_stiffness is None else coupler_stiffness),
                 float(params.coupler_damping if coupler_damping is None else coupler_damping),
                 float(params.coupler_offset))


def parse_cars(text: str, where: str = "--cars") -> list:
    """``"CL/CTH,CL/CTH,..."`` -> [(C_L, C_theta), ...]; ParameterError names the car."""
    out = []
    for i, part in enumerate(str(text).split(","), 1):
        bits = part.strip().split("/")
        try:
            if len(bits) != 2:
                raise ValueError
            a, b = float(bits[0]), float(bits[1])
            if not (math.isfinite(a) and math.isfinite(b)):
                raise ValueError
        except ValueError:
            raise ParameterError(f"{where}: car {i}: expected CL/CTH (two finite numbers), got {part!r}") from None
        out.append((a, b))
    return out


def cars_from_file(path) -> tuple:
    """``(cars, coupler_stiffness or None, coupler_damping or None)`` of a train file (YAML:
    ``cars: [{cl, cth}, ...]``, optional ``coupler_stiffness``, ``coupler_damping``)."""
    from maglev_core.files import load_yaml, read_text
    text = read_text(path, "train file", ParameterError)
    data = load_yaml(text, path, "train file", ParameterError)
    if not isinstance(data, dict) or not isinstance(data.get("cars"), list) or not data["cars"]:
        raise ParameterError(f"{path}: expected a mapping with a non-empty list 'cars'")
    unknown = sorted(set(data) - {"cars", "coupler_stiffness", "coupler_damping"})
    if unknown:
        raise ParameterError(f"{path}: unknown key(s) {', '.join(unknown)}")
    cars = []
    for i, c in enumerate(data["cars"], 1):
        if not isinstance(c, dict) or set(c) != {"cl", "cth"}:
            raise ParameterError(f"{path}: cars[{i}]: expected {{cl, cth}}, got {c!r}")
        try:
            a, b = float(c["cl"]), float(c["cth"])
            if not (math.isfinite(a) and math.isfinite(b)) or isinstance(c["cl"], bool) or isinstance(c["cth"], bool):
                raise ValueError
        except (TypeError, ValueError):
            raise ParameterError(f"{path}: cars[{i}]: cl and cth must be finite numbers, got {c!r}") from None
        cars.append((a, b))

    def opt(key):
        v = data.get(key)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ParameterError(f"{path}: {key}: expected a finite number >= 0, got {v!r}")
        return float(v)
    return cars, opt("coupler_stiffness"), opt("coupler_damping")


def car_gains(gains, n_cars: int) -> list:
    """One gains object per car: a single one (every car's), or a list of N."""
    if isinstance(gains, (list, tuple)):
        if len(gains) != n_cars:
            raise ParameterError(f"gains: {len(gains)} given for a train of {n_cars} cars")
        return [simplify_gains(g) for g in gains]
    return [simplify_gains(gains)] * n_cars


@dataclass(frozen=True)
class TrainSystem:
    """The linearised train at one speed: the continuous plant x' = A x + B u (N blocks of Eq. 15,
    coupled), the feedback u = K x + K_i xi with xi' = C_s x (the gap integrals of PID frames),
    the closed loop :attr:`A_cl`, and each car's equilibrium.

    State order: car by car, each in the order of Eq. (16) (36 states); then, with integral
    action, the 16 gap integrals of each car."""

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    Ki: np.ndarray
    Cs: np.ndarray
    A_cl: np.ndarray
    equilibria: tuple
    n_cars: int

    @property
    def has_integral(self) -> bool:
        return self.Ki.shape[1] > 0


def train_system(params: VehicleParams, train: Train, speed_mps: float, gains) -> TrainSystem:
    """Assemble the train's linear model at ``speed_mps`` (see :class:`TrainSystem`)."""
    n = train.n_cars
    gl = car_gains(gains, n)
    eqs = tuple(equilibrium(params, ld) for ld in train.loads(params, speed_mps))
    N = N_STATES * n
    A = np.zeros((N, N))
    B = np.zeros((N, N))
    K = np.zeros((N, N))
    st = structure(params)
    integ = [g.has_integral for g in gl]
    n_int = N_MAGNETS * sum(integ)
    Ki = np.zeros((N, n_int))
    Cs = np.zeros((n_int, N))
    col = 0
    for i, (eq, g) in enumerate(zip(eqs, gl)):
        ss = state_space(params, eq, g)
        s = slice(N_STATES * i, N_STATES * (i + 1))
        A[s, s], B[s, s], K[s, s] = ss.A, ss.B, ss.K
        if integ[i]:
            # the car's integral block of Eq. (15) with PID: u_n += ki_n xi_n, xi' = s (= H q)
            cur = N_STATES * i + np.arange(20, 36)
            ki_gain = ss.A_cl[20:36, 36:52] * params.inductance     # diag(ki) (A_cl holds ki / L0)
            Ki[cur, col:col + N_MAGNETS] = ki_gain
            Cs[col:col + N_MAGNETS, N_STATES * i + np.arange(N_DOF) * 2] = st.H
            col += N_MAGNETS
    train.add_couplers(A, params, N_STATES * np.arange(n), _BODY_POS, _BODY_VEL)
    A_pd = A + B @ K
    if n_int:
        A_cl = np.zeros((N + n_int, N + n_int))
        A_cl[:N, :N] = A_pd
        A_cl[:N, N:] = B @ Ki
        A_cl[N:, :N] = Cs
    else:
        A_cl = A_pd
    return TrainSystem(A, B, K, Ki, Cs, A_cl, eqs, n)


def sampled_closed_loop(sysm: TrainSystem, T: float, delay_samples: int = 0) -> np.ndarray:
    """Transition matrix of the sampled train loop: zero-order hold of the voltages computed
    from the state at t_(k-d) (as :func:`maglev_core.analysis.eigen.reduced_discrete_closed_loop`
    for one car), integral action as the controller's forward-Euler sum xi_(k+1) = xi_k + T s_k.
    State: plant, integrals, then d queued inputs."""
    from maglev_core.model.statespace import sampled_loop, zoh
    coils = np.array([N_STATES * i + k for i in range(sysm.n_cars) for k in range(20, 36)])
    Phi, Gam = zoh(sysm.A, sysm.B[:, coils], T)
    return sampled_loop(Phi, Gam, sysm.K[coils, :], sysm.Ki[coils, :], sysm.Cs, T, delay_samples)


# --------------------------------------------------------------------------
# the reduced train loop (what the search uses)
# --------------------------------------------------------------------------
#: the car body's heave and pitch (and their rates) in the reduced state X = [q, q', y] of one car
REDUCED_BODY_POS, REDUCED_BODY_VEL, REDUCED_CAR_STATES = (0, 1), (10, 11), 2 * N_DOF + 8


@dataclass(frozen=True)
class ReducedTrain:
    """The train in the reduced coordinates of :func:`maglev_core.model.reduced_open_loop`
    (28 states per car: the spectrum of Eq. 15 less its structural modes, the currents at
    -R/L0 and the gap integrals that never reach the mechanics): X' = A X + B v with v = Kx X +
    Kz Z, and the controllers' integrals Z' = Zx X. The couplers act on the car bodies as in
    :func:`train_system`."""

    A: np.ndarray
    B: np.ndarray
    Kx: np.ndarray
    Kz: np.ndarray
    Zx: np.ndarray

    def continuous(self) -> np.ndarray:
        n, r = self.A.shape[0], self.Kz.shape[1]
        M = np.zeros((n + r, n + r))
        M[:n, :n] = self.A + self.B @ self.Kx
        if r:
            M[:n, n:] = self.B @ self.Kz
            M[n:, :n] = self.Zx
        return M

    def sampled(self, T: float, delay_samples: int = 0) -> np.ndarray:
        """Transition matrix with zero-order hold and a delay of d samples (as
        :func:`maglev_core.analysis.eigen.reduced_discrete_closed_loop` for one car)."""
        from maglev_core.model.statespace import sampled_loop, zoh
        Phi, Gam = zoh(self.A, self.B, T)
        return sampled_loop(Phi, Gam, self.Kx, self.Kz, self.Zx, T, delay_samples)


class ReducedTrainBuilder:
    """:func:`reduced_train` at any speed of one train and gains, for a search.

    What does not depend on the speed is computed once: each car's effective load direction
    (:meth:`Train.effective_coefficients`, a linear solve), its gains and the couplers' terms
    (:meth:`Train.coupler_terms`). A speed then costs only what changes with it: each car's
    linearisation (Eqs. 6, 13) and the block assembly.

    Parameters
    ----------
    params : VehicleParams
    train : Train
    gains : one gains object (every car's) or a list of N (:func:`car_gains`)
    """

    def __init__(self, params: VehicleParams, train: Train, gains):
        self.params = params
        self.gains = car_gains(gains, train.n_cars)
        self.coefficients = [(float(a), float(b)) for a, b in train.effective_coefficients(params)]
        self.couplers = train.coupler_terms(params, REDUCED_CAR_STATES * np.arange(train.n_cars),
                                            REDUCED_BODY_POS, REDUCED_BODY_VEL)

    def __call__(self, speed_mps: float) -> ReducedTrain:
        """The :class:`ReducedTrain` at ``speed_mps``."""
        p = self.params
        parts = []
        for (cl, cth), g in zip(self.coefficients, self.gains):
            # the equilibrium's k_i, k_c (:func:`equilibrium` less the currents the loop never uses)
            k_i, k_c = linearisation_constants(p, equilibrium_forces(p, aero_load(p, speed_mps, cl, cth)))
            A, B, _ = reduced_open_loop(p, k_i, k_c)
            parts.append((A, B) + reduced_feedback(p, k_i, g))
        n = len(parts)
        rs = [kz.shape[1] for _, _, _, kz, _ in parts]
        N, M, R = REDUCED_CAR_STATES * n, 8 * n, sum(rs)
        A = np.zeros((N, N))
        B = np.zeros((N, M))
        Kx = np.zeros((M, N))
        Kz = np.zeros((M, R))
        Zx = np.zeros((R, N))
        o = 0
        for i, (a, b, kx, kz, zx) in enumerate(parts):
            s, u = slice(REDUCED_CAR_STATES * i, REDUCED_CAR_STATES * (i + 1)), slice(8 * i, 8 * (i + 1))
            A[s, s], B[s, u], Kx[u, s] = a, b, kx
            if rs[i]:
                Kz[u, o:o + rs[i]] = kz
                Zx[o:o + rs[i], s] = zx
                o += rs[i]
        for index, value in self.couplers:
            A[index] -= value
        return ReducedTrain(A, B, Kx, Kz, Zx)


def reduced_train(params: VehicleParams, train: Train, speed_mps: float, gains) -> ReducedTrain:
    """The train's :class:`ReducedTrain` at ``speed_mps`` (one speed; a search builds a
    :class:`ReducedTrainBuilder` once)."""
    return ReducedTrainBuilder(params, train, gains)(speed_mps)


def dominant_car_frame(vector: np.ndarray, params: VehicleParams, offsets) -> tuple:
    """``(car, frame)`` (1-based) whose gaps move most in an eigenvector of a reduced train loop
    (car i's q at ``offsets[i]``): the largest norm of a frame's four gap fluctuations s = H q."""
    H = structure(params).H
    norms = [[float(np.linalg.norm(s[4 * j:4 * j + 4])) for j in range(params.n_frames)]
             for s in (H @ vector[o:o + N_DOF] for o in offsets)]
    i, j = np.unravel_index(int(np.argmax(np.abs(np.array(norms)))), (len(norms), params.n_frames))
    return int(i) + 1, int(j) + 1
