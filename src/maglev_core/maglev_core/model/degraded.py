"""The degraded vehicle: equilibrium and linearised loop with magnets out (no ROS).

A magnet *out* is an open coil: no current, no force, its voltage goes nowhere. Two rules say
who carries the load it carried; both are stated here and in docs/faults.md.

**Reported** (the default, what a vehicle designed to hover with a magnet out does): the coil's
supply reports the open coil to its frame's controller, which shares the frame's load between its
remaining magnets. The frame must still carry the force and the moment (about its centre) its four
magnets carried at the load (Eq. 13), F_j = sum_k F_m0,jk and M_j = sum_k l_ek F_m0,jk, so the
car body and the secondary springs see nothing change; the remaining magnets take the least-squares
(minimum-norm) forces that give both, f = A^T (A A^T)^-1 [F_j; M_j] with A = [1 ...; l_ek ...] over
the remaining k (exact with two remaining, refused with one: a lone magnet cannot hold a frame's
moment). Their feedforward is R I_n for those forces at delta0, so every remaining gap stays at
delta0 and the equilibrium holds there, with each magnet's own k_i, k_c (Eq. 6 at its share). All
coils share the inductance L0 at delta0, so the reduced loop of
:class:`maglev_core.model.statespace.ReducedLoop` holds with these k_i, k_c (an open coil has
k_i = k_c = 0), integral action included. The share is linear in the healthy forces,
F = P F_m0 (:func:`sharing_matrix`), hence linear in the dynamic pressure like the healthy one.

**Unreported** (nobody told the laws): each frame's law keeps the healthy feedforward R I0,jk and
its gap feedback, so the load moves, by the PD's proportional term, onto the remaining magnets.
For every remaining magnet n with gain kp_n (V/m), in steady state:

    V_n = R I0_n + kp_n (delta_n - delta0),   I_n = V_n / R,   F_n = C_f I_n^2 / delta_n^2,

and the ten mechanical equations of Eqs. (2)-(3) at rest fix the gaps delta_n
(:func:`unreported_equilibrium`, Newton's method from the healthy equilibrium). The loop is
linearised about that equilibrium, not about delta0 where it no longer holds: each magnet has its
own k_i,n = 2 C_f I_n / delta_n^2, k_c,n = 2 F_n / delta_n and inductance L_n = 2 C_f / delta_n,
so the reduction does not hold and :func:`unreported_state_space` builds the 36 states of Eq. (16).
Integral action is refused there: a frame's remaining integrators could share its load in any of
a line of ways, so the equilibrium would depend on the loop's path.

Either way a remaining magnet whose equilibrium force (current) reaches 0 has lost its load: the
degraded vehicle's magnet lock (Eq. 14 at the degraded equilibrium).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from maglev_core.errors import ParameterError
from maglev_core.model.equilibrium import AeroLoad, equilibrium
from maglev_core.model.gains import Gains, simplify_gains
from maglev_core.model.params import N_DOF, N_MAGNETS, N_STATES, VehicleParams
from maglev_core.model.statespace import structure

_NAME = re.compile(r"^f([1-9])m([1-9])$")

#: Newton's method: the residual force that counts as balanced, relative to the static magnet load
NEWTON_RTOL = 1e-10
NEWTON_MAX_ITER = 60


def magnet_index(params: VehicleParams, name: str) -> int:
    """0-based index (f1m1 = 0 ... f4m4 = 15) of the magnet named ``f{j}m{k}``."""
    m = _NAME.match(str(name).strip())
    nf, nm = params.n_frames, params.n_magnets_per_frame
    if not m or not (1 <= int(m.group(1)) <= nf and 1 <= int(m.group(2)) <= nm):
        raise ParameterError(f"magnet {name!r}: expected f{{j}}m{{k}} with frame j = 1..{nf} and "
                             f"magnet k = 1..{nm} (e.g. f1m4)")
    return (int(m.group(1)) - 1) * nm + int(m.group(2)) - 1


def parse_magnets_out(params: VehicleParams, spec) -> tuple:
    """The magnets out, as sorted 0-based indices, from ``"f1m1,f2m4"`` or a list of names.

    ``""``, ``"none"`` and ``[]`` are the healthy vehicle. A name given twice is an error (it
    names the magnet), and so is every magnet of one frame out (that frame has no suspension)."""
    if spec is None:
        return ()
    if isinstance(spec, str):
        items = [s for s in (t.strip() for t in spec.split(",")) if s]
        if items == ["none"]:
            items = []
    else:
        items = list(spec)
    out = []
    for name in items:
        n = magnet_index(params, name)
        if n in out:
            raise ParameterError(f"magnet {name!r} is named twice among the magnets out")
        out.append(n)
    nm = params.n_magnets_per_frame
    for j in range(params.n_frames):
        if all(j * nm + k in out for k in range(nm)):
            raise ParameterError(f"every magnet of frame {j + 1} is out: that frame has no suspension "
                                 "left (at most three of a frame's magnets can be out)")
    return tuple(sorted(out))


def magnet_names_of(params: VehicleParams, indices) -> list:
    nm = params.n_magnets_per_frame
    return [f"f{n // nm + 1}m{n % nm + 1}" for n in indices]


def _pd_gains(gains):
    g = simplify_gains(gains)
    if g.has_integral:
        raise ParameterError("magnets out: the loop has integral action (ki != 0); a frame's remaining "
                             "integrators can share its load in any of a line of ways, so its degraded "
                             "equilibrium depends on the path: give PD gains (ki = 0)")
    if isinstance(g, Gains):
        return np.full(N_MAGNETS, g.kp), np.full(N_MAGNETS, g.kd)
    kp, kd, _ = g.arrays()
    return kp, kd


@dataclass(frozen=True)
class DegradedEquilibrium:
    """The degraded vehicle's equilibrium at one load (arrays of 16, ordered f1m1..f4m4).

    Attributes
    ----------
    load : AeroLoad
    magnets_out : 0-based indices of the open coils
    q : the ten displacements (m, rad) of Eq. (16)'s order (heave down, pitch front down)
    gap : delta_n, m
    current : I_n, A (0 for an open coil)
    force : F_n, N
    k_i, k_c : Eq. (6) at each magnet's own gap and current (0 for an open coil)
    inductance : L_n = 2 C_f / delta_n, H
    feedforward : the healthy equilibrium voltages R I0,n the laws add (V)
    """

    load: AeroLoad
    magnets_out: tuple
    q: np.ndarray
    gap: np.ndarray
    current: np.ndarray
    force: np.ndarray
    k_i: np.ndarray
    k_c: np.ndarray
    inductance: np.ndarray
    feedforward: np.ndarray

    @property
    def remaining(self) -> np.ndarray:
        m = np.ones(N_MAGNETS, dtype=bool)
        m[list(self.magnets_out)] = False
        return m

    @property
    def locked(self) -> bool:
        """A remaining magnet's current (and force) has reached 0: it carries no load."""
        return bool(np.any(self.force[self.remaining] <= 0.0) or np.any(self.current[self.remaining] <= 0.0))

    @property
    def min_current(self) -> float:
        return float(np.min(self.current[self.remaining]))

    def as_equilibrium(self):
        """The :class:`maglev_core.model.Equilibrium` of the remaining magnets (shape (4, 4)) for
        the eigen-analysis: k_i = k_c = 0 and force, current NaN on an open coil (it has no
        equilibrium force, so Eq. 14's test passes over it)."""
        from maglev_core.model.equilibrium import Equilibrium
        live = self.remaining
        force = np.where(live, self.force, np.nan).reshape(4, 4)
        current = np.where(live, self.current, np.nan).reshape(4, 4)
        return Equilibrium(self.load, force, current, self.k_i.reshape(4, 4), self.k_c.reshape(4, 4))

    @property
    def weakest_magnet(self) -> int:
        """0-based index of the remaining magnet with the smallest current."""
        idx = np.flatnonzero(self.remaining)
        return int(idx[int(np.argmin(self.current[idx]))])


def sharing_matrix(params: VehicleParams, magnets_out) -> np.ndarray:
    """P (16 x 16): the reported rule's forces F = P F_m0 from the healthy ones (module docstring).

    Block diagonal per frame; the identity with no magnet out (a frame's healthy forces are affine
    in l_ek, Eq. 13, so their least-squares share over all four is themselves). Raises
    :class:`ParameterError` for a frame left with one magnet."""
    nm = params.n_magnets_per_frame
    out = set(int(n) for n in magnets_out)
    P = np.zeros((N_MAGNETS, N_MAGNETS))
    l_e = np.asarray(params.l_e, dtype=float)
    C = np.vstack([np.ones(nm), l_e])                      # [F_j; M_j] = C F_m0,j
    for j in range(params.n_frames):
        idx = [j * nm + k for k in range(nm)]
        keep = [k for k in range(nm) if j * nm + k not in out]
        if len(keep) == nm:
            P[np.ix_(idx, idx)] = np.eye(nm)
            continue
        if len(keep) < 2:
            raise ParameterError(f"frame {j + 1} has {len(keep)} magnet{'s' if len(keep) != 1 else ''} left: "
                                 "the reported rule needs two on a frame to carry its force and moment "
                                 "(at most two of a frame's magnets out)")
        A = C[:, keep]
        share = A.T @ np.linalg.solve(A @ A.T, C)           # (len(keep), nm)
        for r, k in enumerate(keep):
            P[j * nm + k, idx] = share[r]
    return P


def shared_equilibrium(params: VehicleParams, load: AeroLoad, magnets_out) -> DegradedEquilibrium:
    """The reported rule's equilibrium at ``load`` (module docstring): every gap at delta0, the
    remaining magnets' forces the least-squares share of their frame's healthy ones."""
    from maglev_core.model.equilibrium import equilibrium_forces, linearisation_constants
    out = tuple(sorted(int(n) for n in magnets_out))
    force = sharing_matrix(params, out) @ equilibrium_forces(params, load).reshape(-1)
    force[list(out)] = 0.0
    k_i, k_c = linearisation_constants(params, force)
    root = np.sqrt(np.clip(force, 0.0, None))
    current = 2.0 * params.delta0 / params.N_m * root / np.sqrt(params.mu0 * params.A_m)
    return DegradedEquilibrium(load=load, magnets_out=out, q=_healthy_q(params, load),
                               gap=np.full(N_MAGNETS, params.delta0), current=current, force=force,
                               k_i=k_i, k_c=k_c, inductance=np.full(N_MAGNETS, params.inductance),
                               feedforward=params.R * current)


class NoEquilibrium(ParameterError):
    """No degraded equilibrium at this load (the frames' net stiffness vanished: a fold)."""


def _external(params, st, load):
    ext = np.zeros(N_DOF)
    ext[0] = params.m_c * params.g
    ext[2::2] = params.m_b * params.g
    ext -= st.G.T @ np.full(len(st.G), params.m_c * params.g / len(st.G))
    ext[0] -= load.lift
    ext[1] += load.moment
    return ext


def _healthy_q(params, load):
    from maglev_core.model.equilibrium import static_car_body_offset
    q = np.zeros(N_DOF)
    q[0], q[1] = static_car_body_offset(params, load)
    return q


def unreported_equilibrium(params: VehicleParams, load: AeroLoad, magnets_out, gains,
                         q_start=None) -> DegradedEquilibrium:
    """The equilibrium of the module's rule with ``magnets_out`` (0-based indices) open.

    ``gains``: the loop's PD gains (their kp moves the load); ``q_start``: where Newton's method
    starts (default: the healthy equilibrium). Raises :class:`NoEquilibrium` when it finds none.
    """
    kp, _ = _pd_gains(gains)
    st = structure(params)
    out = tuple(sorted(int(n) for n in magnets_out))
    live = np.ones(N_MAGNETS)
    live[list(out)] = 0.0
    eq0 = equilibrium(params, load)
    I0 = np.nan_to_num(eq0.current.reshape(-1), nan=0.0)
    Cf, R, d0 = params.force_constant, params.R, params.delta0
    g_i = kp / R                                   # dI/d(delta) of the PD in steady state (A/m)
    ext = _external(params, st, load)
    H, Ks = st.H, st.Ks
    q = _healthy_q(params, load) if q_start is None else np.array(q_start, dtype=float)
    scale = params.static_magnet_load
    ok = False
    for _ in range(NEWTON_MAX_ITER):
        gap = d0 + H @ q
        if np.any(gap <= 0.0):
            break
        cur = live * (I0 + g_i * (gap - d0))
        force = Cf * (cur / gap) ** 2
        res = ext - Ks @ q - H.T @ force
        norm = float(np.max(np.abs(res)))
        if norm <= NEWTON_RTOL * scale:
            ok = True
            break
        dF = live * (2.0 * Cf * cur / gap ** 2 * g_i - 2.0 * Cf * cur ** 2 / gap ** 3)
        J = -Ks - H.T @ (dF[:, None] * H)
        try:
            dq = np.linalg.solve(J, -res)
        except np.linalg.LinAlgError:
            break
        # damped: never move a gap by more than a quarter of what is left of it
        step = float(np.max(np.abs(H @ dq)))
        lim = 0.25 * float(np.min(gap))
        q = q + (dq if step <= lim else dq * (lim / step))
    if not ok:
        raise NoEquilibrium(f"no degraded equilibrium with {', '.join(magnet_names_of(params, out)) or 'no magnet'} "
                            f"out at lift {load.lift:.6g} N, moment {load.moment:.6g} N m "
                            "(the frames' net stiffness vanished)")
    gap = d0 + H @ q
    cur = live * (I0 + g_i * (gap - d0))
    force = Cf * (cur / gap) ** 2
    k_i = 2.0 * Cf * cur / gap ** 2
    k_c = 2.0 * force / gap
    return DegradedEquilibrium(load=load, magnets_out=out, q=q, gap=gap, current=cur, force=force,
                               k_i=k_i, k_c=k_c, inductance=2.0 * Cf / gap, feedforward=R * I0)


def unreported_state_space(params: VehicleParams, deq: DegradedEquilibrium, gains):
    """``(A, B, K)`` of Eq. (15) about the degraded equilibrium ``deq`` (36 states of Eq. 16,
    16 coil voltage inputs, the PD's K with u = K x; see the module docstring)."""
    kp, kd = _pd_gains(gains)
    st = structure(params)
    L = deq.inductance
    live = deq.remaining
    ki, kc = deq.k_i, deq.k_c
    A = np.zeros((N_STATES, N_STATES))
    pos = np.arange(N_DOF) * 2
    vel = pos + 1
    cur = np.arange(20, 36)
    A[pos, vel] = 1.0
    A[np.ix_(vel, pos)] = st.M_inv[:, None] * (-st.Ks + st.H.T @ (kc[:, None] * st.H))
    A[np.ix_(vel, vel)] = st.M_inv[:, None] * (-st.Cs)
    A[np.ix_(vel, cur)] = -st.M_inv[:, None] * (st.H.T * ki[None, :])
    # coil n (Eq. 5 linearised at its own gap): di/dt = (u - R i) / L_n + (I_n / delta_n) ds/dt,
    # and I_n / delta_n = k_i,n / L_n; an open coil keeps only the structural -R/L0, no input
    A[np.ix_(cur, vel)] = ((ki / L) * live)[:, None] * st.H
    A[cur, cur] = np.where(live, -params.R / L, -params.R / params.inductance)
    B = np.zeros((N_STATES, N_MAGNETS))
    B[cur, np.arange(N_MAGNETS)] = np.where(live, 1.0 / L, 0.0)
    K = np.zeros((N_MAGNETS, N_STATES))
    K[:, pos] = kp[:, None] * st.H
    K[:, vel] = kd[:, None] * st.H
    return A, B, K


def unreported_loop_eigenvalues(params: VehicleParams, deq: DegradedEquilibrium, gains,
                              control_period=None, delay_samples: int = 0):
    """``(lam, z)`` of the degraded closed loop: continuous (z None), or sampled at
    ``control_period`` with zero-order hold and ``delay_samples`` of computation delay
    (lam = log(z)/T). Every state of Eq. (16) is in it, the structural poles too."""
    A, B, K = unreported_state_space(params, deq, gains)
    if control_period is None:
        return np.linalg.eigvals(A + B @ K), None
    from maglev_core.model.statespace import sampled_loop, zoh
    T = float(control_period)
    Phi, Gam = zoh(A, B, T)
    F = sampled_loop(Phi, Gam, K, np.zeros((N_MAGNETS, 0)), np.zeros((0, N_STATES)), T, int(delay_samples))
    z = np.linalg.eigvals(F)
    with np.errstate(divide="ignore"):
        return np.log(z.astype(complex)) / T, z


__all__ = ["DegradedEquilibrium", "NoEquilibrium", "magnet_index", "magnet_names_of", "parse_magnets_out",
           "shared_equilibrium", "sharing_matrix", "unreported_equilibrium", "unreported_loop_eigenvalues",
           "unreported_state_space"]
