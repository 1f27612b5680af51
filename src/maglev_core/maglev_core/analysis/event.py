"""The closed loop's response to unsteady aerodynamic events (:mod:`maglev_core.model.events`),
and whether the gap survives them.

The steady load sets the equilibrium and the controllers' feedforward (R I0 of Eq. 6); an event
is a load the loop must reject. Its load enters the car body (Eqs. 2-3 with the increments of
Eq. 4): heave force -dF (heave is positive down), pitch moment +dM.

``plant="linear"``: Eq. (15) at the steady equilibrium, exact.
    Continuous control: x' = A_cl x + E d(t), advanced with a first-order hold of d over each
    step ``dt`` (exact for a load linear within a step, which a table is and the smooth shapes
    are to O(dt^2)). Sampled control at rate f: the plant advanced over each period T = 1/f with
    the voltage held and the load first-order held, the controllers' integrals and a delay of d
    periods as :func:`maglev_core.analysis.response.closed_loop_transition` builds them.
``plant="nonlinear"``: the core's :class:`~maglev_core.model.plant.NonlinearPlant` closed by the
    frame laws of :mod:`maglev_core.laws` at the control rate (the loop the ROS nodes run),
    the load held over each period from its value at the period's start (as the ROS plant
    applies a load sample stamped t_k), the chopper's limits of the vehicle file applied.

A *known* event (``known=True``) is fed forward as well: the feedforward is the exact inverse
of the linear model that keeps every gap at delta0 while the car body rides the event on its
secondary suspension: the frames held, the magnets carry the spring forces (the least-squares
share of each frame's heave and pitch over its four magnets), and the voltage is
L0 di/dt + R i of those currents. In the linear continuous loop the gaps then do not move at all;
a sampled loop (the sampled and nonlinear responses, and the controller nodes) computes it each
period from the known load of the period's start (:class:`KnownFeedforward`).

Outputs are at the sample instants (every ``dt``, or every control period). The gap, coil
current and voltage are absolute (m, A, V); the changes are from the steady equilibrium.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from maglev_core import model
from maglev_core.errors import EventError
from maglev_core.model import N_MAGNETS, N_STATES, Gains
from maglev_core.model.params import VehicleParams
from maglev_core.model.plant import STOP_TOLERANCE_M, NonlinearPlant
from maglev_core.model.statespace import foh, zoh

#: verdicts of an event: the gap stays at or above the allowed minimum; it goes below it; the
#: magnet reaches the stop (gap 0: the hard limit); the steady loop itself is unstable
VERDICTS = ("clear", "margin_violated", "contact", "unstable")
#: after the last event ends, the response runs on (when no duration is given) until the
#: loop's slowest mode has decayed to e^-SETTLE_DECAYS (about 0.7 %) of what it was: at least
#: SETTLE_S, at most MAX_SETTLE_S (s)
SETTLE_DECAYS = 5.0
SETTLE_S = 1.0
MAX_SETTLE_S = 60.0
PLANTS = ("linear", "nonlinear")


def gap_verdict(min_gap_m: float, min_allowed_gap_m: float, contact_gap_m: float = STOP_TOLERANCE_M) -> str:
    """The transient verdict of a smallest gap, the one rule of the event response, the monitor,
    ``maglev run`` and ``maglev analyze``: ``contact`` at or below ``contact_gap_m`` (a magnet on
    the stop: the plant's tolerance of it; 0 for the linear model, which has no stop),
    ``margin_violated`` below the allowed minimum, else ``clear``."""
    if min_gap_m <= contact_gap_m:
        return "contact"
    if min_gap_m < min_allowed_gap_m:
        return "margin_violated"
    return "clear"


def gap_transient(t, gaps, names, min_allowed_gap_m: float, limits=()) -> dict:
    """The smallest gap measured signals show (a plant's history, a log: (n,) s and (n, 16 N) m
    with their ``names``, ``f{j}m{k}`` or a train's ``car{i}/f{j}m{k}``), where and when, and its
    :func:`gap_verdict`: what ``maglev run`` and ``maglev analyze`` report of a transient."""
    gaps = np.asarray(gaps, dtype=float)
    i, j = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
    name = str(names[j])
    car, _, own = name.rpartition("/")
    f, k = own[1:].split("m")
    g = float(gaps[i, j])
    return {"min_gap_mm": 1e3 * g, "max_gap_mm": 1e3 * float(np.max(gaps)),
            "worst_magnet": 4 * (int(f) - 1) + int(k), "worst_magnet_name": name,
            "worst_car": int(car[3:]) if car else None, "t_min_gap_s": float(t[i]),
            "min_allowed_gap_mm": 1e3 * float(min_allowed_gap_m),
            "verdict": gap_verdict(g, min_allowed_gap_m), "limits_reached": list(limits)}


@dataclass(frozen=True)
class LimitHit:
    """When and where the chopper first reached a limit (s, the paper's magnet number)."""
    what: str
    t_s: float
    magnet: int
    steps: int

    def to_dict(self) -> dict:
        return {"limit": self.what, "first_t_s": self.t_s, "first_magnet": self.magnet,
                "steps_at_limit": self.steps}


@dataclass(frozen=True)
class EventResponse:
    """The loop's response to events: every magnet's gap, current and voltage in time.

    Attributes
    ----------
    t : (n,) s
    gap, current, voltage : (n, 16) absolute gap (m), coil current (A), coil voltage (V);
        columns ``names`` (f{j}m{k}; magnet n = 4(j-1)+k)
    gap0, current0, voltage0 : (16,) the steady equilibrium's (m, A, V)
    min_allowed_gap : the vehicle file's limit (m); the stop at 0 is the hard one
    stable : the steady loop at this speed is stable (its eigenvalues)
    limits : the chopper's limits reached (nonlinear plant)
    """

    t: np.ndarray
    gap: np.ndarray
    current: np.ndarray
    voltage: np.ndarray
    gap0: np.ndarray
    current0: np.ndarray
    voltage0: np.ndarray
    names: tuple
    speed_kmh: float
    cl: float
    cth: float
    events: tuple
    plant: str
    control_rate_hz: float | None
    delay_samples: int
    min_allowed_gap: float
    stable: bool
    limits: tuple = field(default=())

    # ---- the numbers ------------------------------------------------------
    @property
    def min_gap_m(self) -> float:
        return float(np.min(self.gap))

    @property
    def max_gap_m(self) -> float:
        return float(np.max(self.gap))

    @property
    def worst_magnet(self) -> int:
        """The paper's number n = 4(j - 1) + k of the magnet with the smallest gap."""
        return int(np.unravel_index(int(np.argmin(self.gap)), self.gap.shape)[1]) + 1

    @property
    def t_min_gap_s(self) -> float:
        return float(self.t[np.unravel_index(int(np.argmin(self.gap)), self.gap.shape)[0]])

    @property
    def max_abs_current_change_a(self) -> float:
        return float(np.max(np.abs(self.current - self.current0)))

    @property
    def max_abs_voltage_change_v(self) -> float:
        return float(np.max(np.abs(self.voltage - self.voltage0)))

    @property
    def verdict(self) -> str:
        if not self.stable:
            return "unstable"
        return gap_verdict(self.min_gap_m, self.min_allowed_gap,
                           STOP_TOLERANCE_M if self.plant == "nonlinear" else 0.0)

    def summary(self) -> dict:
        """The numbers ``maglev event --json`` prints (the smallest gap's by :func:`gap_transient`,
        the verdict this response's)."""
        tr = gap_transient(self.t, self.gap, self.names, self.min_allowed_gap,
                           [h.to_dict() for h in self.limits])
        del tr["worst_car"]                  # a lone car
        return {
            "speed_kmh": self.speed_kmh, "cl": self.cl, "cth": self.cth,
            "plant": self.plant, "control_rate_hz": self.control_rate_hz,
            "delay_samples": self.delay_samples,
            "events": [e.to_dict() for e in self.events],
            "duration_s": float(self.t[-1]), **tr,
            "max_abs_current_change_a": self.max_abs_current_change_a,
            "max_abs_voltage_change_v": self.max_abs_voltage_change_v,
            "verdict": self.verdict, "steady_loop_stable": self.stable,
        }

    def plot(self, magnets=None, axes=None, title=None):
        """Gaps, coil currents and voltages over the event (three panels)."""
        from maglev_core.plot.figures import plot_event_response
        return plot_event_response(self, magnets=magnets, axes=axes, title=title)


# --------------------------------------------------------------------------
def _disturbance(params, speed_kmh, events, t):
    """(unknown (n, 2), known (n, 2)): the events' (dF, dM) at ``t`` (N, N m), car 1."""
    v = speed_kmh * model.KMH
    unit = model.aero_load(params, v, 1.0, 1.0)
    out = []
    for known in (False, True):
        cl, cth = _coefficients([e for e in events if e.known == known], t)
        out.append(np.column_stack([unit.lift * cl, unit.moment * cth]))
    return out


def _coefficients(events, t):
    from maglev_core.model.events import event_coefficients
    return event_coefficients(events, t, car=1)


def _load_input(params):
    """E (36, 2): the car body's accelerations per unit (dF, dM)."""
    st = model.structure(params)
    E = np.zeros((N_STATES, 2))
    E[1, 0] = -st.M_inv[0]        # lift up: heave (down) decelerates
    E[3, 1] = st.M_inv[1]         # moment: pitch front down
    return E


def feedforward_model(params: VehicleParams, ss) -> tuple:
    """The known event's feedforward as a small linear system: z' = Az z + Ez d (z: the car
    body's heave, heave rate, pitch, pitch rate with the frames held), the currents that hold
    every gap at delta0 ``Ci z`` and the voltage change ``Cff z + Dff d`` (module docstring)."""
    A, B = ss.A, ss.B
    E = _load_input(params)
    c4 = np.arange(4)
    vel_f = np.arange(2, model.N_DOF) * 2 + 1           # the frames' velocity rows
    cur = np.arange(20, 36)
    Az, Ez = A[np.ix_(c4, c4)], E[c4]
    Ci = -np.linalg.pinv(A[np.ix_(vel_f, cur)]) @ A[np.ix_(vel_f, c4)]
    Binv = np.diag(1.0 / np.diag(B)[cur])
    Acc = A[np.ix_(cur, cur)]
    Cff = Binv @ (Ci @ Az - Acc @ Ci)
    Dff = Binv @ (Ci @ Ez)
    return Az, Ez, Ci, Cff, Dff


class KnownFeedforward:
    """The feedforward of known events in a sampled loop (the controller nodes' and the core's
    nonlinear and sampled responses): each period ``voltages(d)`` gives the 16 voltage changes
    Cff z + Dff d for the known load increments ``d`` = (dF, dM) of the period's start, and
    advances the car body's model z with ``d`` held over the period (zero-order hold, as the
    load is). Its matrices depend on the equilibrium (k_i of each magnet), not on the gains."""

    def __init__(self, params: VehicleParams, eq, T: float):
        ss = model.state_space(params, eq, Gains(0.0, 0.0))
        Az, Ez, _, self.Cff, self.Dff = feedforward_model(params, ss)
        self.Pz, self.Gz = zoh(Az, Ez, float(T))
        self.z = np.zeros(4)

    def voltages(self, d) -> np.ndarray:
        d = np.asarray(d, dtype=float)
        u = self.Cff @ self.z + self.Dff @ d
        self.z = self.Pz @ self.z + self.Gz @ d
        return u

    def reset(self):
        self.z = np.zeros(4)


def _checked(params, speed_kmh, cl, cth, events, plant, control_rate_hz):
    """The events checked, and the steady point they disturb (its equilibrium)."""
    if not events:
        raise EventError("no event given")
    for e in events:
        if e.car != 1:
            raise EventError(f"event on car {e.car}: a lone car's response takes events on car 1 "
                             "(a train's events act per car over ROS)")
    return _steady_point(params, speed_kmh, cl, cth, plant, control_rate_hz)


def _steady_point(params, speed_kmh, cl, cth, plant, control_rate_hz):
    """The equilibrium of the steady load at the speed, for a plant that can run there."""
    if plant not in PLANTS:
        raise EventError(f"plant {plant!r}: choose one of {', '.join(PLANTS)}")
    if plant == "nonlinear" and not control_rate_hz:
        raise EventError("the nonlinear plant runs the sampled loop the controllers close: give a "
                         "control rate")
    eq = model.equilibrium(params, model.aero_load(params, speed_kmh * model.KMH, cl, cth))
    if eq.locked:
        j, k = eq.weakest_magnet
        raise EventError(f"magnet f{j}m{k} has no equilibrium force at {speed_kmh} km/h with "
                         f"C_L {cl}, C_theta {cth} (Eq. 14 violated): no steady loop to disturb")
    return eq


def event_response(params: VehicleParams, speed_kmh: float, cl: float, cth: float, gains,
                   events, control_rate_hz: float | None = None, delay_samples: int = 0,
                   plant: str = "linear", duration_s: float | None = None, dt: float = 1e-3,
                   substeps: int = 1, initial: dict | None = None,
                   load_rate_hz: float | None = None) -> EventResponse:
    """The loop's response to ``events`` (:class:`~maglev_core.model.events.AeroEvent`) at one
    speed and steady load (module docstring). ``duration_s`` defaults to the last event's end
    plus the time the loop's slowest mode takes to decay (:data:`SETTLE_DECAYS`); ``dt`` is the
    output step of the continuous linear loop; ``initial``: displacements at t = 0 on top of the
    equilibrium (e.g. ``{"z_b1": 1e-4}``, as a scenario's ``disturbance``; default none);
    ``load_rate_hz`` (nonlinear plant): the load is sampled at this rate and held, as the ROS
    plant holds the aero node's samples (default: every control period)."""
    from maglev_core.analysis.response import closed_loop_transition
    events = tuple(events)
    eq = _checked(params, speed_kmh, cl, cth, events, plant, control_rate_hz)
    if not dt > 0 or (duration_s is not None and not duration_s > 0):
        raise EventError(f"duration ({duration_s} s) and dt ({dt} s) must be positive")
    gains = model.simplify_gains(gains)
    F, _, step = closed_loop_transition(params, speed_kmh, cl, cth, gains, control_rate_hz, dt,
                                        delay_samples)
    # the verdict of the loop's stability is the reduced loop's (analysis.eigen), which leaves out
    # the structural eigenvalues (the integrals of the 8 gap combinations no frame motion makes
    # sit at exactly z = 1 and move nothing)
    from maglev_core.analysis.eigen import loop_eigenvalues
    lam, _ = loop_eigenvalues(params, eq.k_i, eq.k_c, gains,
                              1.0 / control_rate_hz if control_rate_hz else None, delay_samples)
    decay = -float(np.max(lam.real))
    stable = decay > 0
    if duration_s is None:
        settle = SETTLE_S
        if stable:
            settle = min(max(SETTLE_S, SETTLE_DECAYS / decay), MAX_SETTLE_S)
        duration_s = max(e.end_s for e in events) + settle
    n_steps = int(round(duration_s / step))
    t = np.arange(n_steps + 1) * step
    I0 = np.nan_to_num(eq.current.reshape(-1), nan=0.0)
    V0 = params.R * I0
    gap0 = np.full(N_MAGNETS, params.delta0)
    common = dict(names=tuple(params.magnet_names()), speed_kmh=float(speed_kmh), cl=float(cl),
                  cth=float(cth), events=events, plant=plant,
                  control_rate_hz=float(control_rate_hz) if control_rate_hz else None,
                  delay_samples=int(delay_samples), min_allowed_gap=params.min_allowed_gap,
                  stable=stable, gap0=gap0, current0=I0, voltage0=V0)
    if plant == "nonlinear":
        ts = t
        if load_rate_hz:
            if not load_rate_hz > 0:
                raise EventError(f"load rate {load_rate_hz} Hz must be positive")
            P_ns = int(round(1e9 / load_rate_hz))
            ts = (np.round(t * 1e9).astype(np.int64) // P_ns * P_ns) * 1e-9   # the latest sample
        gap, cur, volt, limits = _nonlinear(params, speed_kmh, cl, cth, gains, events, t, step,
                                            int(delay_samples), substeps, initial, ts)
        return EventResponse(t=t, gap=gap, current=cur, voltage=volt, limits=limits, **common)
    du, dk = _disturbance(params, speed_kmh, events, t)
    ss = model.state_space(params, eq, gains)
    from maglev_core.analysis.response import initial_state
    x0 = initial_state(params, N_STATES, **(initial or {}))
    if control_rate_hz:
        s, i, u = _linear_sampled(params, ss, gains, F, du, dk, step, int(delay_samples), x0)
    else:
        s, i, u = _linear_continuous(params, ss, du, dk, dt, x0)
    return EventResponse(t=t, gap=gap0 + s, current=I0 + i, voltage=V0 + u, **common)


def _linear_continuous(params, ss, du, dk, dt, x0):
    """Gap, current and voltage changes (n, 16) of x' = A_cl x + E d_u + (E + B Dff) d_k + B Cff z."""
    n = ss.A_cl.shape[0]
    E = np.zeros((n, 2))
    E[:N_STATES] = _load_input(params)
    Bv = np.zeros((n, N_MAGNETS))
    Bv[:N_STATES] = ss.B[:, 20:36]
    Az, Ez, _, Cff, Dff = feedforward_model(params, ss)
    nw = n + 4
    Aw = np.zeros((nw, nw))
    Aw[:n, :n] = ss.A_cl
    Aw[:n, n:] = Bv @ Cff
    Aw[n:, n:] = Az
    Ew = np.zeros((nw, 4))
    Ew[:n, :2] = E
    Ew[:n, 2:] = E + Bv @ Dff
    Ew[n:, 2:] = Ez
    Phi, G0, G1 = foh(Aw, Ew, dt)
    D = np.hstack([du, dk])
    W = np.zeros((len(D), nw))
    W[0, :N_STATES] = x0
    for k in range(len(D) - 1):
        W[k + 1] = Phi @ W[k] + G0 @ D[k] + G1 @ (D[k + 1] - D[k])
    Cs, _ = model.gap_output_matrix(params, n)
    X, Z = W[:, :n], W[:, n:]
    u = X[:, :N_STATES] @ ss.K[20:36, :].T + Z @ Cff.T + dk @ Dff.T
    if n > N_STATES:                                    # integral action: ki xi
        u = u + X[:, N_STATES:N_STATES + N_MAGNETS] * (ss.A_cl[20:36, 36:52].diagonal() / np.diag(ss.B)[20:36])
    return X @ Cs.T, X[:, 20:36], u


def _linear_sampled(params, ss, gains, F, du, dk, T, d, x0):
    """The sampled loop of ``F`` (closed_loop_transition) driven by the load (first-order hold over
    each period) and, for known events, the feedforward computed with the feedback at t_k."""
    n = F.shape[0]
    ni = N_MAGNETS if gains.has_integral else 0
    E = _load_input(params)
    Phi, G0, G1 = foh(ss.A, E, T)
    _, Gam = zoh(ss.A, ss.B, T)
    Gu = Gam[:, 20:36]
    kf = KnownFeedforward(params, ss.equilibrium, T)
    Ku = ss.K[20:36, :]
    Ki = np.eye(N_MAGNETS) * (gains.ki if isinstance(gains, Gains) else np.array(gains.ki))
    D = du + dk
    steps = len(D)
    X = np.zeros((steps, n))
    X[0, :N_STATES] = x0
    U = np.zeros((steps, N_MAGNETS))            # the voltage change applied over [t_k, t_k+1)
    c = N_STATES + ni                            # the delay chain's newest slot
    for k in range(steps):
        x = X[k]
        uff = kf.voltages(dk[k])
        if d == 0:
            U[k] = Ku @ x[:N_STATES] + (Ki @ x[N_STATES:N_STATES + ni] if ni else 0.0) + uff
        else:
            U[k] = x[n - N_MAGNETS:n]
        if k + 1 == steps:
            break
        nxt = F @ x
        nxt[:N_STATES] += G0 @ D[k] + G1 @ (D[k + 1] - D[k])
        if d == 0:
            nxt[:N_STATES] += Gu @ uff
        else:
            nxt[c:c + N_MAGNETS] += uff
        X[k + 1] = nxt
    Cs, _ = model.gap_output_matrix(params, n)
    return X @ Cs.T, X[:, 20:36], U


def _law_kind(gains) -> str:
    return "pid" if gains.has_integral else "pd"


class ClosedLoop:
    """The core's nonlinear plant closed by the frame laws of :mod:`maglev_core.laws` at period
    ``T`` (the loop the ROS nodes close: the laws' feedforward at the steady load, a computation
    delay of d periods, the vehicle file's chopper limits), stepped one period at a time.

    ``voltages(feedforward)`` is the voltage applied over the next period (the laws' answer to the
    gaps now, plus a feedforward, through the delay queue); ``advance(V, increment)`` steps the
    plant with it and the load's increment (dF, dM) held over the period."""

    def __init__(self, params: VehicleParams, speed_kmh: float, cl: float, cth: float, gains,
                 T: float, delay_samples: int = 0, substeps: int = 1, initial: dict | None = None):
        from maglev_core.laws import make_law
        if not isinstance(gains, Gains):
            raise EventError("the nonlinear plant's loop takes the paper's uniform gains (kp, kd[, ki])")
        self.params, self.T = params, float(T)
        self.steady = model.aero_load(params, speed_kmh * model.KMH, cl, cth)
        self.plant = NonlinearPlant(params, substeps=substeps, voltage_limit=params.voltage_limit,
                                    current_limit=params.current_limit)
        self.plant.reset(self.steady, initial)
        self.laws = [make_law(_law_kind(gains), params, j, gains) for j in range(1, params.n_frames + 1)]
        for law in self.laws:
            law.set_load(self.steady)
        self._nm = params.n_magnets_per_frame
        self.queue = deque([params.R * self.plant.currents()] * int(delay_samples))
        self.hits = {"voltage": [None, 0], "current": [None, 0]}
        self.k = 0

    @property
    def t(self) -> float:
        return self.k * self.T

    def voltages(self, feedforward=None) -> np.ndarray:
        g, r = self.plant.gaps(), self.plant.gap_rates()
        nm = self._nm
        V = np.concatenate([law.voltages(g[nm * i:nm * (i + 1)], r[nm * i:nm * (i + 1)], self.T)
                            for i, law in enumerate(self.laws)])
        if feedforward is not None:
            V = V + feedforward
        if self.queue:
            self.queue.append(V)
            V = self.queue.popleft()
        return V

    def advance(self, V, increment=(0.0, 0.0)):
        dF, dM = increment
        self.plant.set_load(model.AeroLoad(self.steady.lift + dF, self.steady.moment + dM))
        self.plant.step(V, self.T)
        for what, flags in (("voltage", self.plant.voltage_limited), ("current", self.plant.current_limited)):
            if flags.any():
                h = self.hits[what]
                if h[0] is None:
                    h[0] = (self.t, int(np.argmax(flags)) + 1)
                h[1] += 1
        if not self.plant.is_finite():
            raise EventError(f"the nonlinear plant diverged at t = {self.t:.4f} s")
        self.k += 1

    def limits(self) -> tuple:
        return tuple(LimitHit(what, h[0][0], h[0][1], h[1]) for what, h in self.hits.items() if h[0])


def _nonlinear(params, speed_kmh, cl, cth, gains, events, t, T, d, substeps, initial=None, t_load=None):
    """The core's nonlinear plant closed by the frame laws at period T (module docstring)."""
    loop = ClosedLoop(params, speed_kmh, cl, cth, gains, T, d, substeps, initial)
    du, dk = _disturbance(params, speed_kmh, events, t if t_load is None else t_load)
    kf = None
    if any(e.known for e in events):
        kf = KnownFeedforward(params, model.equilibrium(params, loop.steady), T)
    n = len(t)
    gap = np.empty((n, N_MAGNETS))
    cur = np.empty((n, N_MAGNETS))
    volt = np.empty((n, N_MAGNETS))
    lim = params.voltage_limit
    for k in range(n):
        gap[k], cur[k] = loop.plant.gaps(), loop.plant.currents()
        V = loop.voltages(None if kf is None else kf.voltages(dk[k]))
        volt[k] = V if lim is None else np.clip(V, -lim, lim)
        if k + 1 == n:
            break
        loop.advance(V, du[k] + dk[k])
    return gap, cur, volt, loop.limits()


def nonlinear_response(params: VehicleParams, speed_kmh: float, cl: float, cth: float, gains,
                       control_rate_hz: float, duration_s: float, initial: dict | None = None,
                       delay_samples: int = 0, substeps: int = 1) -> EventResponse:
    """The core's nonlinear plant closed by the frame laws at ``control_rate_hz`` from the
    equilibrium plus ``initial`` displacements (e.g. ``{"z_b1": 1e-4}``), the steady load only:
    what the ROS loop does at a constant speed without events (an :class:`EventResponse` with no
    events; its verdict is the smallest gap's)."""
    from maglev_core.analysis.eigen import check_delay, loop_eigenvalues
    eq = _steady_point(params, speed_kmh, cl, cth, "nonlinear", control_rate_hz)
    if not duration_s > 0:
        raise EventError(f"duration ({duration_s} s) must be positive")
    gains = model.simplify_gains(gains)
    T = 1.0 / float(control_rate_hz)
    check_delay(delay_samples, T)
    lam, _ = loop_eigenvalues(params, eq.k_i, eq.k_c, gains, T, delay_samples)
    t = np.arange(int(round(duration_s / T)) + 1) * T
    gap, cur, volt, limits = _nonlinear(params, speed_kmh, cl, cth, gains, (), t, T, int(delay_samples),
                                        substeps, initial)
    I0 = np.nan_to_num(eq.current.reshape(-1), nan=0.0)
    return EventResponse(t=t, gap=gap, current=cur, voltage=volt, gap0=np.full(N_MAGNETS, params.delta0),
                         current0=I0, voltage0=params.R * I0, names=tuple(params.magnet_names()),
                         speed_kmh=float(speed_kmh), cl=float(cl), cth=float(cth), events=(),
                         plant="nonlinear", control_rate_hz=float(control_rate_hz),
                         delay_samples=int(delay_samples), min_allowed_gap=params.min_allowed_gap,
                         stable=bool(np.max(lam.real) < 0), limits=limits)


# --------------------------------------------------------------------------
@dataclass(frozen=True)
class SurvivalResult:
    """The largest factor on the events' amplitudes the vehicle survives (its min gap stays at
    or above the allowed one) at one speed; ``factor`` None: none up to ``max_factor``."""
    speed_kmh: float
    factor: float | None
    min_gap_mm_at_factor: float | None
    max_factor: float
    evaluations: int

    def to_dict(self) -> dict:
        return {"speed_kmh": self.speed_kmh, "survivable_factor": self.factor,
                "min_gap_mm_at_factor": self.min_gap_mm_at_factor,
                "searched_up_to": self.max_factor, "evaluations": self.evaluations}


def survivable_factor(params: VehicleParams, speed_kmh: float, cl: float, cth: float, gains,
                      events, max_factor: float = 100.0, rtol: float = 1e-3,
                      **options) -> SurvivalResult:
    """The largest k with every event's amplitude times k leaving the smallest gap at or above
    the vehicle file's ``min_allowed_gap`` (bisection on k; the linear plant's gap deviation is
    linear in k, so it is also the exact ratio, which the bisection reproduces)."""
    events = tuple(events)
    n = [0]

    def ok(k):
        n[0] += 1
        r = event_response(params, speed_kmh, cl, cth, gains, [e.scaled(k) for e in events], **options)
        return r.verdict == "clear", r

    good, r_lo = ok(1e-9)
    if not good:
        return SurvivalResult(float(speed_kmh), None, None, max_factor, n[0])
    lo, hi = 0.0, None
    top, r_top = ok(max_factor)
    if top:
        return SurvivalResult(float(speed_kmh), max_factor, 1e3 * r_top.min_gap_m, max_factor, n[0])
    hi = max_factor
    k = 1.0 if max_factor > 1.0 else 0.5 * max_factor
    while hi - lo > rtol * max(lo, 1e-6):
        good, r = ok(k)
        if good:
            lo, r_lo = k, r
        else:
            hi = k
        k = 0.5 * (lo + hi)
    return SurvivalResult(float(speed_kmh), lo if lo > 0 else None,
                          1e3 * r_lo.min_gap_m if lo > 0 else None, max_factor, n[0])
