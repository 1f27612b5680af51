"""Equilibrium and linearised state space of the 10-DOF, 16-magnet vehicle.

Paper equations implemented here:

* Eq. (4)  aerodynamic lift and pitching moment, :func:`aero_load`;
* Eqs. (6), (12), (13) equilibrium magnet forces, currents and the
  linearisation constants k_i, k_c, :func:`equilibrium`; Eq. (14) as
  :attr:`Equilibrium.locked`;
* Eqs. (2), (3), (7), (10), (11), (15)-(17) the state space ``A, B, K`` in the
  state order of Eq. (16), :func:`state_space`, with the PID variant
  (integral of each magnet's gap error) as extra states.

Conventions: heave z positive downward (a positive gap fluctuation
s_jk = z_bj + l_ek theta_bj opens the gap), pitch positive with the front
(positive x) down, lift positive upward, pitching moment positive when it
loads the front magnets (the sign of Eqs. 12-13 as printed).

Besides the full matrices a *reduced* closed loop of the same spectrum is
built for fast eigen-analysis: the four coil currents of a frame act on the
rigid frame only through the heave force P_j = sum_k k_i,jk i_jk and the
pitch moment Q_j = sum_k l_ek k_i,jk i_jk, and all coils share the pole
-R/L0, so the 8 remaining current combinations are unobservable modes at
exactly -R/L0 (and, with integral action, 8 integrator combinations at 0 that
never reach the mechanics). The reduced model has 28 states (36 with PID)
and the same eigenvalues as Eq. (15) apart from those structural modes.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from maglev_core.model.params import N_DOF, N_MAGNETS, N_STATES, VehicleParams
from maglev_core.model.gains import Gains, simplify_gains
from maglev_core.model.equilibrium import Equilibrium


# --------------------------------------------------------------------------
# structural matrices (operating-point independent)
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class _Structure:
    M_inv: np.ndarray      # (10,) inverse masses/inertias
    Ks: np.ndarray         # (10,10) secondary stiffness matrix
    Cs: np.ndarray         # (10,10) secondary damping matrix
    H: np.ndarray          # (16,10) gap fluctuation s = H q
    frame_rows: np.ndarray  # indices of the 8 frame DOFs in q
    L0: float
    R: float
    G: np.ndarray = None   # (8,10) secondary spring elongations: e = G q (spring i of frame j)


@lru_cache(maxsize=16)
def structure(params: VehicleParams) -> _Structure:
    """Mass, secondary-suspension and gap-geometry matrices of Eqs. (2), (3), (7)."""
    nf, nm = params.n_frames, params.n_magnets_per_frame
    G = []
    for j in range(nf):
        for lb in params.l_b:
            g = np.zeros(N_DOF)
            g[0] = 1.0
            g[1] = params.l_c[j] + lb
            g[2 + 2 * j] = -1.0
            g[3 + 2 * j] = -lb
            G.append(g)
    G = np.array(G)
    Ks = params.k_s * G.T @ G
    Cs = params.c_s * G.T @ G
    H = np.zeros((nf * nm, N_DOF))
    for j in range(nf):
        for k in range(nm):
            H[j * nm + k, 2 + 2 * j] = 1.0
            H[j * nm + k, 3 + 2 * j] = params.l_e[k]
    masses = np.array([params.m_c, params.I_c] + [params.m_b, params.I_b] * nf)
    return _Structure(M_inv=1.0 / masses, Ks=Ks, Cs=Cs, H=H, G=G,
                      frame_rows=np.arange(2, N_DOF), L0=params.inductance, R=params.R)


# --------------------------------------------------------------------------
# full state space of Eq. (15)
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class StateSpace:
    """x' = A x + B u, u = K x (Eq. 15), state order of Eq. (16).

    With integral action (``gains.ki != 0``) the closed loop :attr:`A_cl`
    has 16 more states, the integrals of each magnet's gap fluctuation,
    ordered like the currents.
    """

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    A_cl: np.ndarray
    gains: Gains
    equilibrium: Equilibrium

    @property
    def n_states(self) -> int:
        return self.A_cl.shape[0]


def _pos(d):
    return 2 * d


def _vel(d):
    return 2 * d + 1


def state_space(params: VehicleParams, eq: Equilibrium, gains) -> StateSpace:
    """Matrices A, B, K of Eq. (15) (Appendix 2) at one equilibrium.

    ``gains``: a :class:`Gains` (the paper's uniform loop) or a :class:`LoopGains` (per frame
    or per magnet: row n of K carries magnet n's gains).
    """
    gains = simplify_gains(gains)
    st = structure(params)
    ki = eq.k_i.reshape(-1)
    kc = eq.k_c.reshape(-1)
    L0 = st.L0
    stiff = st.M_inv[:, None] * (-st.Ks + st.H.T @ (kc[:, None] * st.H))
    damp = st.M_inv[:, None] * (-st.Cs)
    magnet = -st.M_inv[:, None] * (st.H.T * ki[None, :])        # (10,16)
    A = np.zeros((N_STATES, N_STATES))
    pos = np.arange(N_DOF) * 2
    vel = pos + 1
    A[pos, vel] = 1.0
    A[np.ix_(vel, pos)] = stiff
    A[np.ix_(vel, vel)] = damp
    cur = np.arange(20, 36)
    A[np.ix_(vel, cur)] = magnet
    A[np.ix_(cur, vel)] = (ki / L0)[:, None] * st.H
    A[cur, cur] = -st.R / L0
    B = np.zeros((N_STATES, N_STATES))
    B[cur, cur] = 1.0 / L0
    K = np.zeros((N_STATES, N_STATES))
    if isinstance(gains, Gains):
        K[np.ix_(cur, pos)] = gains.kp * st.H
        K[np.ix_(cur, vel)] = gains.kd * st.H
        ki_gain = gains.ki
    else:
        kp_m, kd_m, ki_m = gains.arrays()
        K[np.ix_(cur, pos)] = kp_m[:, None] * st.H
        K[np.ix_(cur, vel)] = kd_m[:, None] * st.H
        ki_gain = ki_m
    A_pd = A + B @ K
    if gains.has_integral:
        n = N_STATES + N_MAGNETS
        A_cl = np.zeros((n, n))
        A_cl[:N_STATES, :N_STATES] = A_pd
        A_cl[np.ix_(np.arange(36, 52), pos)] = st.H           # xi' = s
        A_cl[cur, np.arange(36, 52)] = np.asarray(ki_gain) / L0   # u += ki xi
    else:
        A_cl = A_pd
    return StateSpace(A=A, B=B, K=K, A_cl=A_cl, gains=gains, equilibrium=eq)


def gap_output_matrix(params: VehicleParams, n_states: int = N_STATES):
    """C_s, C_v with s = C_s x and ds/dt = C_v x for the 16 gaps (rows f{j}m{k})."""
    st = structure(params)
    Cs = np.zeros((N_MAGNETS, n_states))
    Cv = np.zeros((N_MAGNETS, n_states))
    Cs[:, np.arange(N_DOF) * 2] = st.H
    Cv[:, np.arange(N_DOF) * 2 + 1] = st.H
    return Cs, Cv


# --------------------------------------------------------------------------
# reduced closed loop (same spectrum, fewer states)
# --------------------------------------------------------------------------
def _reduced_blocks(params: VehicleParams, k_i: np.ndarray, k_c: np.ndarray):
    st = structure(params)
    ki = np.asarray(k_i).reshape(-1)
    kc = np.asarray(k_c).reshape(-1)
    H = st.H
    fr = st.frame_rows
    S = (H.T * ki[None, :])[fr, :]                  # (8,16): y = S i
    SH = S @ H                                      # (8,10)
    SKiH = (S * ki[None, :]) @ H                    # (8,10)
    stiff = st.M_inv[:, None] * (-st.Ks + H.T @ (kc[:, None] * H))
    damp = st.M_inv[:, None] * (-st.Cs)
    E = np.zeros((N_DOF, len(fr)))
    E[fr, np.arange(len(fr))] = -st.M_inv[fr]
    return st, SH, SKiH, stiff, damp, E


def reduced_open_loop(params: VehicleParams, k_i, k_c):
    """Reduced plant X' = A_r X + B_r v, X = [q, q', y] (28 states), v = S u / L0.

    Returns ``(A_r, B_r, SH)``; the control law of Eq. (11) in these
    coordinates is v = (kp SH q + kd SH q' + ki S xi) / L0.
    """
    st, SH, SKiH, stiff, damp, E = _reduced_blocks(params, k_i, k_c)
    n = 2 * N_DOF + 8
    A = np.zeros((n, n))
    A[0:10, 10:20] = np.eye(N_DOF)
    A[10:20, 0:10] = stiff
    A[10:20, 10:20] = damp
    A[10:20, 20:28] = E
    A[20:28, 10:20] = SKiH / st.L0
    A[20:28, 20:28] = -st.R / st.L0 * np.eye(8)
    B = np.zeros((n, 8))
    B[20:28, :] = np.eye(8)
    return A, B, SH


def _integral_basis(M: np.ndarray, tol: float = 1e-12):
    """``(B, C)`` with M = C B, B an orthonormal basis (r x 16) of M's row space.

    M = S diag(k_I) (8 x 16) maps the 16 gap integrals to the force and moment they exert on
    the frames; only its row space reaches the mechanics, so the reduced loop carries the r
    integral states Y = B xi (r = 8 for the paper's PID; fewer when some frames have no
    integral action).
    """
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    r = int(np.sum(s > tol * max(float(s[0]) if len(s) else 0.0, 1e-300)))
    return Vt[:r], U[:, :r] * s[:r]


class ReducedLoop:
    """Builder of the reduced continuous closed loop for fixed gains.

    The operating point enters only through k_i and k_c; everything else is
    filled once into a template, so that :meth:`matrix` is cheap in a search.
    28 states for PD, 36 with uniform integral action (Y = S xi), 28 + r with per-magnet
    integral gains (Y = B xi, see :func:`_integral_basis`).

    ``gains``: :class:`Gains` or :class:`LoopGains` (per frame or per magnet). All coils of a
    vehicle share the pole -R/L0, so the net force and moment of each frame's currents obey a
    closed equation whatever each magnet's gains: the reduction holds for per-magnet gains too.
    """

    def __init__(self, params: VehicleParams, gains):
        gains = simplify_gains(gains)
        st = structure(params)
        self._st = st
        self.gains = gains
        self._uniform = isinstance(gains, Gains)
        L0 = st.L0
        n_int = 8 if (gains.has_integral and self._uniform) else 0
        n = 2 * N_DOF + 8 + n_int
        A = np.zeros((n, n))
        A[0:10, 10:20] = np.eye(N_DOF)
        A[10:20, 10:20] = st.M_inv[:, None] * (-st.Cs)
        fr = st.frame_rows
        A[10 + fr, 20 + np.arange(8)] = -st.M_inv[fr]
        A[20:28, 20:28] = -st.R / L0 * np.eye(8)
        if n_int:
            A[20:28, 28:36] = gains.ki / L0 * np.eye(8)
        self._template = A
        self._stiff0 = st.M_inv[:, None] * (-st.Ks)
        self._Minv_col = st.M_inv[:, None]
        self._HT = st.H.T.copy()
        self._HT_fr = st.H.T[fr, :].copy()      # (8,16)
        self._H = st.H
        self._inv_L = 1.0 / L0
        if self._uniform:
            self._kp_L = gains.kp / L0
            self._kd_L = gains.kd / L0
        else:
            self._kp_m, self._kd_m, self._ki_m = gains.arrays()

    def matrix(self, k_i, k_c) -> np.ndarray:
        ki = np.asarray(k_i, dtype=float).reshape(-1)
        kc = np.asarray(k_c, dtype=float).reshape(-1)
        H = self._H
        if self._uniform:
            A = self._template.copy()
            A[10:20, 0:10] = self._stiff0 + self._Minv_col * ((self._HT * kc) @ H)
            SH = (self._HT_fr * ki) @ H                    # (8,10)
            SKiH = (self._HT_fr * (ki * ki)) @ H           # (8,10)
            A[20:28, 0:10] = self._kp_L * SH
            A[20:28, 10:20] = self._inv_L * SKiH + self._kd_L * SH
            if self.gains.has_integral:
                A[28:36, 0:10] = SH
            return A
        S = self._HT_fr * ki                               # (8,16): y = S i
        SKiH = (S * ki) @ H
        Bi = Ci = None
        if self.gains.has_integral:
            Bi, Ci = _integral_basis(S * self._ki_m)
        r = 0 if Bi is None else Bi.shape[0]
        A = np.zeros((28 + r, 28 + r))
        A[:28, :28] = self._template
        A[10:20, 0:10] = self._stiff0 + self._Minv_col * ((self._HT * kc) @ H)
        A[20:28, 0:10] = self._inv_L * ((S * self._kp_m) @ H)
        A[20:28, 10:20] = self._inv_L * (SKiH + (S * self._kd_m) @ H)
        if r:
            A[20:28, 28:] = self._inv_L * Ci
            A[28:, 0:10] = Bi @ H
        return A


def reduced_feedback(params: VehicleParams, k_i, gains):
    """The sampled controller in the reduced coordinates of :func:`reduced_open_loop`.

    Returns ``(Kx, Kz, Zx)``: the input v = S u / L0 computed from a sample is
    v = Kx X + Kz Z, with X the 28 reduced plant states and Z the r integral states, which the
    controller's forward-Euler sum advances as Z_{k+1} = Z_k + T Zx X_k (r = 0 for PD).
    """
    gains = simplify_gains(gains)
    st = structure(params)
    ki = np.asarray(k_i, dtype=float).reshape(-1)
    L0 = st.L0
    H = st.H
    S = st.H.T[st.frame_rows, :] * ki                      # (8,16)
    n = 2 * N_DOF + 8
    Kx = np.zeros((8, n))
    if isinstance(gains, Gains):
        SH = S @ H
        Kx[:, 0:10] = gains.kp / L0 * SH
        Kx[:, 10:20] = gains.kd / L0 * SH
        if not gains.has_integral:
            return Kx, np.zeros((8, 0)), np.zeros((0, n))
        Zx = np.zeros((8, n))
        Zx[:, 0:10] = SH
        return Kx, gains.ki / L0 * np.eye(8), Zx
    kp_m, kd_m, ki_m = gains.arrays()
    Kx[:, 0:10] = ((S * kp_m) @ H) / L0
    Kx[:, 10:20] = ((S * kd_m) @ H) / L0
    if not gains.has_integral:
        return Kx, np.zeros((8, 0)), np.zeros((0, n))
    Bi, Ci = _integral_basis(S * ki_m)
    Zx = np.zeros((Bi.shape[0], n))
    Zx[:, 0:10] = Bi @ H
    return Kx, Ci / L0, Zx


def reduced_closed_loop(params: VehicleParams, k_i, k_c, gains) -> np.ndarray:
    """Continuous closed loop with the spectrum of Eq. (15) less its structural modes.

    28 states for PD; 36 with integral action (Y = S xi).
    """
    return ReducedLoop(params, gains).matrix(k_i, k_c)


def structural_eigenvalues(params: VehicleParams, gains, control_period=None,
                           delay_samples: int = 0) -> np.ndarray:
    """The eigenvalues of Eq. (15) that :func:`reduced_closed_loop` leaves out.

    8 at -R/L0 (current combinations that exert no net force or moment on a
    frame) and, with integral action, 8 at 0 (16 - r with per-magnet integral gains).
    Discrete (z-plane) values when ``control_period`` is given; a computation delay of d
    samples adds 8 d poles at z = 0 (the delayed voltage combinations that reach no frame).
    """
    gains = simplify_gains(gains)
    lam = [-params.R / params.inductance] * 8
    if gains.has_integral:
        if isinstance(gains, Gains):
            n0 = 8
        else:
            eq_ki = np.ones(N_MAGNETS)
            S = structure(params).H.T[structure(params).frame_rows, :] * eq_ki
            n0 = N_MAGNETS - _integral_basis(S * gains.arrays()[2])[0].shape[0]
        lam += [0.0] * n0
    lam = np.array(lam, dtype=complex)
    if control_period is not None:
        z = np.exp(lam * control_period)
        return np.concatenate([z, np.zeros(8 * int(delay_samples), dtype=complex)])
    return lam


# --------------------------------------------------------------------------
# guideway input and discretisation
# --------------------------------------------------------------------------
def guideway_input_matrix(params: VehicleParams, eq: Equilibrium) -> np.ndarray:
    """E_w (36, 32): x' = A x + B u + E_w [r; dr/dt] in the states of Eq. (16).

    The magnet force k_i i - k_c (s - r) puts -k_c r into the frames' equations
    (they carry -sum dF), the coil k_i/L0 (ds/dt - dr/dt) puts -k_i/L0 dr/dt into
    the currents'.
    """
    st = structure(params)
    kc = eq.k_c.reshape(-1)
    kI = eq.k_i.reshape(-1)
    Ew = np.zeros((36, 32))
    vel = np.arange(N_DOF) * 2 + 1
    Ew[vel, :16] = -st.M_inv[:, None] * (st.H.T * kc[None, :])
    Ew[20:36, 16:] = -np.diag(kI / st.L0)
    return Ew


def zoh(A: np.ndarray, B: np.ndarray, T: float):
    """Zero-order-hold discretisation: Phi = e^{AT}, Gamma = int_0^T e^{As} ds B."""
    from scipy.linalg import expm  # local: scipy import is slow, only sampled control needs it
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * T)
    return E[:n, :n], E[:n, n:]


def sampled_loop(Phi, Gam, Kx, Kz, Zx, T: float, delay_samples: int = 0) -> np.ndarray:
    """Transition matrix of a sampled-data loop: x_(k+1) = Phi x_k + Gam u_k with the input held
    over a period, u computed as Kx x + Kz z from the sample d = ``delay_samples`` periods before,
    and the controller's integrals z_(k+1) = z_k + T Zx x_k (forward Euler).

    State: the plant's n, the r integrals, then the m d inputs computed but not yet applied (the
    newest first)."""
    n, m, r = Phi.shape[0], Gam.shape[1], Kz.shape[1]
    d = int(delay_samples)
    N = n + r + m * d
    F = np.zeros((N, N))
    iz = slice(n, n + r)
    if d == 0:
        F[:n, :n] = Phi + Gam @ Kx
        F[:n, iz] = Gam @ Kz
    else:
        F[:n, :n] = Phi
        F[:n, N - m:N] = Gam                      # applied now: computed d samples ago
        c1 = slice(n + r, n + r + m)               # computed now, from this sample
        F[c1, :n] = Kx
        F[c1, iz] = Kz
        for i in range(1, d):                      # the queue moves on by one sample
            F[n + r + m * i:n + r + m * (i + 1), n + r + m * (i - 1):n + r + m * i] = np.eye(m)
    if r:
        F[iz, :n] = T * Zx
        F[iz, iz] = np.eye(r)
    return F


def foh(A, B, dt):
    """x(dt) = Phi x + G0 w0 + G1 (w1 - w0) for w linear over the step."""
    from scipy.linalg import expm
    n, m = B.shape
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n] = A
    M[:n, n:n + m] = B
    M[n:n + m, n + m:] = np.eye(m) / dt
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:n + m], E[:n, n + m:]
