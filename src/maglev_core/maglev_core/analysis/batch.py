"""Batched critical-speed search: many operating configurations at once.

The algorithm is the one of :class:`maglev_core.analysis.search.CriticalSpeedSolver`
(grid in sqrt(q) up to the magnet-lock or maximum load, the golden-section bump
check where the grid saw no crossing, Brent's method on the first bracket), run
in lock-step over a batch of points, so that

* the closed-loop matrices of all active points are built with array
  operations and their eigenvalues come from one stacked ``np.linalg.eigvals``;
* for sampled control the zero-order hold of the open-loop plant, which does not
  depend on the gains, is computed once per grid level for a batch whose plant
  is shared (a map over gains), and with one stacked ``scipy.linalg.expm`` per
  Brent step otherwise;
* a neighbour's root, when it lies in a point's grid bracket, narrows that
  bracket before Brent (``seed``).

Every point equals ``CriticalSpeedSolver.critical_speed`` at the same point to
the solver's tolerance (tests/test_maps.py). Uniform PD/PID gains and delay 0 are
handled here; other loops (per-frame gains, computation delay) go through the
per-point solver (:func:`maglev_core.analysis.search.critical_speeds` does the dispatch: the one
search API for a point and a batch).

Each point carries its own vehicle parameters, so a Monte-Carlo sample of
vehicles (maglev_core.study.robust) is one batch too.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maglev_core import model
from maglev_core.model import KMH, Gains
from maglev_core.model.params import VehicleParams
from maglev_core.modes import DYNAMIC, MAGNET_LOCK, MODE_CODE
from maglev_core.analysis.eigen import DEFAULT_MAX_SPEED_KMH, classify_eigenvalue
from maglev_core.analysis.bracket import refine_bumps



@dataclass
class BatchResult:
    """Critical speed of every point of a batch (arrays of length n).

    critical_speed_kmh is NaN where the loop stays stable up to the maximum speed;
    eig_real/eig_imag the crossing eigenvalue (s-plane), NaN for magnet lock or stable.
    """

    critical_speed_kmh: np.ndarray
    mode: np.ndarray            # int8 codes into MODES
    eig_real: np.ndarray
    eig_imag: np.ndarray
    magnet_lock_speed_kmh: np.ndarray

    @property
    def frequency_hz(self):
        return np.abs(self.eig_imag) / (2.0 * math.pi)

    @classmethod
    def empty(cls, n):
        nan = np.full(n, np.nan)
        return cls(nan.copy(), np.zeros(n, dtype=np.int8), nan.copy(), nan.copy(), nan.copy())

    def take(self, idx):
        return BatchResult(*(getattr(self, f)[idx] for f in
                             ("critical_speed_kmh", "mode", "eig_real", "eig_imag",
                              "magnet_lock_speed_kmh")))

    def put(self, idx, other):
        for f in ("critical_speed_kmh", "mode", "eig_real", "eig_imag", "magnet_lock_speed_kmh"):
            getattr(self, f)[idx] = getattr(other, f)


# --------------------------------------------------------------------------
# per-point physical data
# --------------------------------------------------------------------------
class _Plant:
    """Arrays (leading axis n) of everything a point's closed loop depends on."""

    def __init__(self, params_list, cl, cth, kp, kd, ki):
        n = len(params_list)
        st0 = model.structure(params_list[0])
        self.H = st0.H                                   # geometry: shared
        self.HT_fr = st0.H.T[st0.frame_rows, :].copy()   # (8,16)
        self.fr = st0.frame_rows
        self.GtG = st0.Ks / params_list[0].k_s      # G^T G: spring geometry, shared
        self.shared = len(set(params_list)) == 1
        if self.shared:
            p0 = params_list[0]

            def f(fn):
                return np.full(n, fn(p0), dtype=float)
            self.minv = np.broadcast_to(st0.M_inv, (n, model.N_DOF))
        else:
            def f(fn):
                return np.array([fn(p) for p in params_list], dtype=float)
            self.minv = np.array([[1.0 / p.m_c, 1.0 / p.I_c] + [1.0 / p.m_b, 1.0 / p.I_b] * p.n_frames
                                  for p in params_list])
        self.ks = f(lambda p: p.k_s)
        self.cs = f(lambda p: p.c_s)
        self.L0 = f(lambda p: p.inductance)
        self.R = f(lambda p: p.R)
        self.delta0 = f(lambda p: p.delta0)
        self.kfac = f(lambda p: p.N_m * math.sqrt(p.mu0 * p.A_m) / p.delta0)
        self.W = f(lambda p: p.static_magnet_load)
        self.rho = f(lambda p: p.rho)
        cl = np.broadcast_to(np.asarray(cl, float), (n,))
        cth = np.broadcast_to(np.asarray(cth, float), (n,))
        # magnet load slope a_jk: F_m0 = W - q a (q dynamic pressure)
        if self.shared:
            p = params_list[0]
            dist = model.moment_distribution(p).reshape(-1)
            self.a = (cl[:, None] * p.A_v / p.n_magnets
                      - cth[:, None] * p.A_v * p.L_ref * dist[None, :])
        else:
            self.a = np.array([model.magnet_load_slope(p, c1, c2).reshape(-1)
                               for p, c1, c2 in zip(params_list, cl, cth)])
        self.kp = np.broadcast_to(np.asarray(kp, float), (n,)).copy()
        self.kd = np.broadcast_to(np.asarray(kd, float), (n,)).copy()
        self.ki = np.broadcast_to(np.asarray(ki, float), (n,)).copy()
        self.pid = bool(np.any(self.ki != 0.0))
        if self.pid and not np.all(self.ki != 0.0):
            raise ValueError("a batch mixes PD and PID points; split it by ki == 0")
        # plant identical across points (same vehicle and load slope): the grid's ZOH is shared
        self.shared_plant = self.shared and bool(np.all(self.a == self.a[:1]))
        self.n = n
        self.mirror_basis = _mirror_basis(params_list[0], self.a)

    # -- matrices ---------------------------------------------------------
    def _k(self, idx, q):
        force = self.W[idx, None] - q[:, None] * self.a[idx]
        k_i = self.kfac[idx, None] * np.sqrt(np.clip(force, 0.0, None))
        k_c = 2.0 * force / self.delta0[idx, None]
        return k_i, k_c

    def _mech(self, idx, q, n_states):
        """Open-loop reduced blocks for points idx at pressures q: (m, n_states, n_states)."""
        m = len(idx)
        k_i, k_c = self._k(idx, q)
        H = self.H
        A = np.zeros((m, n_states, n_states))
        A[:, 0:10, 10:20] = np.eye(model.N_DOF)
        minv = self.minv[idx]
        HkcH = np.einsum("ki,nk,kj->nij", H, k_c, H)
        A[:, 10:20, 0:10] = minv[:, :, None] * (-self.ks[idx, None, None] * self.GtG + HkcH)
        A[:, 10:20, 10:20] = minv[:, :, None] * (-self.cs[idx, None, None] * self.GtG)
        A[:, 10 + self.fr, 20 + np.arange(8)] = -minv[:, self.fr]
        SH = np.einsum("rk,nk,kj->nrj", self.HT_fr, k_i, H)               # (m,8,10)
        SKiH = np.einsum("rk,nk,kj->nrj", self.HT_fr, k_i * k_i, H)
        invL = 1.0 / self.L0[idx]
        A[:, 20:28, 10:20] = invL[:, None, None] * SKiH
        A[:, 20:28, 20:28] = (-self.R[idx] * invL)[:, None, None] * np.eye(8)
        return A, SH, invL

    def continuous(self, idx, q):
        n_states = 36 if self.pid else 28
        A, SH, invL = self._mech(idx, q, n_states)
        A[:, 20:28, 0:10] += (self.kp[idx] * invL)[:, None, None] * SH
        A[:, 20:28, 10:20] += (self.kd[idx] * invL)[:, None, None] * SH
        if self.pid:
            A[:, 20:28, 28:36] = (self.ki[idx] * invL)[:, None, None] * np.eye(8)
            A[:, 28:36, 0:10] = SH
        return A

    def zoh(self, idx, q, T):
        """Phi, Gamma of the reduced open loop (block-matrix exponential, batched)."""
        from scipy.linalg import expm
        A, SH, invL = self._mech(idx, q, 28)
        M = np.zeros((len(idx), 36, 36))
        M[:, :28, :28] = A * T
        M[:, 20:28, 28:36] = T * np.eye(8)
        E = expm(M)
        return E[:, :28, :28], E[:, :28, 28:], SH, invL

    def discrete(self, idx, q, T, zoh=None):
        if zoh is None:
            Phi, Gam, SH, invL = self.zoh(idx, q, T)
        else:
            Phi, Gam, SH, invL = zoh
        Kv = np.zeros((len(idx), 8, 28))
        Kv[:, :, 0:10] = (self.kp[idx] * invL)[:, None, None] * SH
        Kv[:, :, 10:20] = (self.kd[idx] * invL)[:, None, None] * SH
        Acl = Phi + Gam @ Kv
        if not self.pid:
            return Acl
        F = np.zeros((len(idx), 36, 36))
        F[:, :28, :28] = Acl
        F[:, :28, 28:] = Gam * (self.ki[idx] * invL)[:, None, None]
        F[:, 28:, 0:10] = T * SH
        F[:, 28:, 28:] = np.eye(8)
        return F


def _mirror_basis(params, a):
    """Orthonormal bases of the fore-aft symmetric and antisymmetric reduced states, or None.

    When the geometry is symmetric (frame j <-> 5-j, magnet k <-> 5-k, springs likewise) and so
    is every point's load (a_jk = a_(5-j)(5-k): lift only, C_theta = 0), the closed loop
    commutes with the mirror P (heaves kept, pitches negated, frames swapped), continuous or
    sampled, and its spectrum is the union of the spectra of the two invariant halves.
    """
    mir = lambda v: np.allclose(np.asarray(v), -np.asarray(v)[::-1], rtol=0, atol=1e-12)  # noqa: E731
    if not (mir(params.l_c) and mir(params.l_b) and mir(params.l_e)) or params.n_frames != 4:
        return None
    a4 = a.reshape(len(a), params.n_frames, params.n_magnets_per_frame)
    if not np.allclose(a4, a4[:, ::-1, ::-1], rtol=1e-13, atol=0.0):
        return None
    # mirror of the 10 DOFs [z_c, th_c, z_b1, th_b1, ..., z_b4, th_b4]
    Pq = np.zeros((10, 10))
    Pq[0, 0], Pq[1, 1] = 1.0, -1.0
    for j in range(4):
        Pq[2 + 2 * (3 - j), 2 + 2 * j] = 1.0
        Pq[3 + 2 * (3 - j), 3 + 2 * j] = -1.0
    Py = Pq[2:, 2:]                               # frame forces/moments y (and integrals Y)
    out = {}
    for n in (28, 36):
        blocks = [Pq, Pq, Py] + ([Py] if n == 36 else [])
        P = np.zeros((n, n))
        o = 0
        for b in blocks:
            k = b.shape[0]
            P[o:o + k, o:o + k] = b
            o += k
        w, V = np.linalg.eigh(P)
        out[n] = (np.ascontiguousarray(V[:, w > 0]), np.ascontiguousarray(V[:, w < 0]))
    return out


class _Evaluator:
    """Largest real part of the closed loop (continuous equivalent when sampled)."""

    def __init__(self, plant: _Plant, T):
        self.plant = plant
        self.T = T
        self._shared_zoh = {}
        self.n_evals = 0

    def eigs(self, idx, q, shared_q=False):
        """Eigenvalues (s-plane; continuous equivalents log z / T) of points idx at q."""
        idx = np.asarray(idx)
        q = np.broadcast_to(np.asarray(q, float), idx.shape).copy()
        self.n_evals += len(idx)
        P = self.plant
        if self.T is None:
            return self._eigvals(P.continuous(idx, q))
        T = self.T
        zoh = None
        if shared_q and P.shared_plant:
            key = float(q[0])
            z0 = self._shared_zoh.get(key)
            if z0 is None:
                z0 = self._shared_zoh[key] = P.zoh(idx[:1], q[:1], T)
            m = len(idx)
            zoh = (np.broadcast_to(z0[0], (m, 28, 28)), np.broadcast_to(z0[1], (m, 28, 8)),
                   np.broadcast_to(z0[2], (m, 8, 10)), 1.0 / P.L0[idx])
        z = self._eigvals(P.discrete(idx, q, T, zoh))
        with np.errstate(divide="ignore"):
            return np.log(z.astype(complex)) / T

    def _eigvals(self, M):
        """Stacked eigenvalues; split into the symmetric and antisymmetric halves when the
        vehicle and its load are symmetric fore and aft (a quarter of the work)."""
        if self.plant.mirror_basis is None:
            return np.linalg.eigvals(M)
        Us, Ua = self.plant.mirror_basis[M.shape[-1]]
        return np.concatenate([np.linalg.eigvals(Us.T @ M @ Us),
                               np.linalg.eigvals(Ua.T @ M @ Ua)], axis=-1)

    def margin(self, idx, q, shared_q=False):
        if len(idx) == 0:
            return np.zeros(0)
        return np.max(self.eigs(idx, q, shared_q).real, axis=1)


# --------------------------------------------------------------------------
# vectorised Brent (the same iteration as bracket.brent, element-wise)
# --------------------------------------------------------------------------
def _brent_vec(f, a, b, fa, fb, rtol):
    a, b, fa, fb = (np.array(x, dtype=float) for x in (a, b, fa, fb))
    xtol = rtol * b
    c, fc = a.copy(), fa.copy()
    d = b - a
    e = d.copy()
    active = np.ones(len(a), dtype=bool)
    for _ in range(100):
        if not active.any():
            break
        sw = active & ((fb > 0) == (fc > 0))
        c[sw], fc[sw] = a[sw], fa[sw]
        d[sw] = e[sw] = (b - a)[sw]
        sw = active & (np.abs(fc) < np.abs(fb))
        a[sw], b[sw], c[sw] = b[sw], c[sw], b[sw]
        fa[sw], fb[sw], fc[sw] = fb[sw], fc[sw], fb[sw]
        tol = 2e-16 * np.abs(b) + 0.5 * xtol
        m = 0.5 * (c - b)
        done = active & ((np.abs(m) <= tol) | (fb == 0.0))
        active &= ~done
        if not active.any():
            break
        interp = active & (np.abs(e) >= tol) & (np.abs(fa) > np.abs(fb))
        with np.errstate(divide="ignore", invalid="ignore"):
            s = fb / fa
            secant = a == c
            p1, q1 = 2.0 * m * s, 1.0 - s
            qq, r = fa / fc, fb / fc
            p2 = s * (2.0 * m * qq * (qq - r) - (b - a) * (r - 1.0))
            q2 = (qq - 1.0) * (r - 1.0) * (s - 1.0)
            p = np.where(secant, p1, p2)
            q = np.where(secant, q1, q2)
            q = np.where(p > 0, -q, q)
            p = np.abs(p)
            accept = interp & (2.0 * p < np.minimum(3.0 * m * q - np.abs(tol * q), np.abs(e * q)))
            newd = np.where(accept, p / q, m)
        e_new = np.where(accept, d, m)
        d = np.where(active, newd, d)
        e = np.where(active, e_new, e)
        a = np.where(active, b, a)
        fa = np.where(active, fb, fa)
        step = np.where(np.abs(d) > tol, d, np.copysign(tol, m))
        b = np.where(active, b + step, b)
        idx = np.flatnonzero(active)
        fb[idx] = f(idx, b[idx])
    return b


# --------------------------------------------------------------------------
# the batched search
# --------------------------------------------------------------------------
def solve_batch(params_list, cl, cth, kp, kd, ki=0.0, control_rate_hz=None, *, grid=10,
                rtol=1e-6, max_speed_kmh=DEFAULT_MAX_SPEED_KMH, seed_order=None,
                stats=None) -> BatchResult:
    """Critical speeds of n points (uniform gains, no computation delay).

    Parameters
    ----------
    params_list : VehicleParams or sequence of n of them
    cl, cth, kp, kd, ki : scalars or arrays of length n
    control_rate_hz : None (continuous) or one rate for the whole batch
    seed_order : optional int array, an order of the points in which neighbours
        follow each other (e.g. a map's C order); a point's bracket is narrowed
        with the root of the point before it in this order when that root lies
        in its grid bracket
    stats : optional dict, receives the number of closed-loop evaluations
    """
    cl_a, cth_a = np.atleast_1d(np.asarray(cl, float)), np.atleast_1d(np.asarray(cth, float))
    n = max(len(np.atleast_1d(x)) for x in (cl, cth, kp, kd, ki))
    if isinstance(params_list, VehicleParams):
        params_list = [params_list] * n
    n = max(n, len(params_list))
    if len(params_list) == 1:
        params_list = list(params_list) * n
    out = BatchResult.empty(n)
    if n == 0:
        return out
    ki_a = np.broadcast_to(np.asarray(ki, float), (n,))
    pid_mask = ki_a != 0.0
    if pid_mask.any() and not pid_mask.all():
        for mask in (pid_mask, ~pid_mask):
            idx = np.flatnonzero(mask)
            sub = solve_batch([params_list[i] for i in idx],
                              *(np.broadcast_to(np.asarray(x, float), (n,))[idx]
                                for x in (cl, cth, kp, kd, ki)),
                              control_rate_hz, grid=grid, rtol=rtol, max_speed_kmh=max_speed_kmh,
                              seed_order=None, stats=stats)
            out.put(idx, sub)
        return out
    T = None if not control_rate_hz else 1.0 / float(control_rate_hz)
    P = _Plant(params_list, cl_a, cth_a, kp, kd, ki)
    ev = _Evaluator(P, T)
    amax = np.max(P.a, axis=1)
    with np.errstate(divide="ignore"):
        q_lock = np.where(amax > 0, P.W / np.where(amax > 0, amax, 1.0), np.inf)
    q_max = 0.5 * P.rho * (max_speed_kmh * KMH) ** 2
    loadless = np.all(P.a == 0.0, axis=1)
    q_top = np.where(loadless, 0.0, np.minimum(q_lock * (1.0 - 1e-12), q_max))
    r_top = np.sqrt(q_top)
    v_lock = np.where(np.isfinite(q_lock), np.sqrt(2.0 * np.where(np.isfinite(q_lock), q_lock, 0.0)
                                                   / P.rho) / KMH, np.nan)
    out.magnet_lock_speed_kmh[:] = v_lock

    root = np.full(n, np.nan)            # sqrt(q) of the crossing
    all_idx = np.arange(n)
    # f(0): unstable at rest?
    f0 = ev.margin(all_idx, np.zeros(n), shared_q=True)
    at_rest = f0 >= 0.0
    root[at_rest] = 0.0
    fs = np.full((n, grid + 1), np.nan)
    fs[:, 0] = f0
    lo = np.zeros(n)
    hi = np.full(n, np.nan)
    flo = f0.copy()
    fhi = np.full(n, np.nan)
    active = ~at_rest & ~loadless
    for level in range(1, grid + 1):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        r = r_top[idx] * level / grid
        # the grid's pressures are shared by all points of one load case and vehicle
        fr = ev.margin(idx, r * r, shared_q=P.shared_plant)
        fs[idx, level] = fr
        hit = fr >= 0.0
        hi[idx[hit]] = r[hit]
        fhi[idx[hit]] = fr[hit]
        lo[idx[~hit]] = r[~hit]
        flo[idx[~hit]] = fr[~hit]
        active[idx[hit]] = False
    no_bracket = np.flatnonzero(~at_rest & ~loadless & np.isnan(hi))
    # bump check (scalar, as the per-point solver does it)
    for i in no_bracket:
        def f1(x, i=i):
            return float(ev.margin(np.array([i]), np.array([x * x]))[0])
        rs = [r_top[i] * k / grid for k in range(grid + 1)]
        br = refine_bumps(f1, rs, list(fs[i]))
        if br is not None:
            lo[i], hi[i], flo[i], fhi[i] = br
    bracketed = np.flatnonzero(~np.isnan(hi) & ~at_rest)
    if len(bracketed):
        _solve_brackets(ev, bracketed, lo, hi, flo, fhi, rtol, root, seed_order)
    # report the crossing pair at the roots
    have = np.flatnonzero(~np.isnan(root))
    if len(have):
        lam = ev.eigs(have, root[have] ** 2)
        k = np.argmax(lam.real, axis=1)
        crit = lam[np.arange(len(have)), k]
        out.eig_real[have] = crit.real
        out.eig_imag[have] = crit.imag
        modes = np.array([MODE_CODE[classify_eigenvalue(c)] for c in crit], dtype=np.int8)
        if P.pid:
            # a PID crossing is classified by the PD mode it continues to (not at rest)
            j = np.flatnonzero((modes == MODE_CODE[DYNAMIC]) & (root[have] > 0.0))
            if len(j):
                modes[j] = _continue_to_pd_batch(P, T, have[j], root[have[j]] ** 2, crit[j])
        out.mode[have] = modes
        out.critical_speed_kmh[have] = np.sqrt(2.0 * root[have] ** 2 / P.rho[have]) / KMH
    rest = np.flatnonzero(np.isnan(root))
    lock = rest[np.isfinite(q_lock[rest]) & (q_lock[rest] * (1.0 - 1e-12) < q_max[rest]) & ~loadless[rest]]
    out.mode[lock] = MODE_CODE[MAGNET_LOCK]
    out.critical_speed_kmh[lock] = v_lock[lock]
    if stats is not None:
        stats["evaluations"] = stats.get("evaluations", 0) + ev.n_evals
        stats["points"] = stats.get("points", 0) + n
    return out


#: number of interleaved waves of the neighbour-seeded solve
_WAVES = 8


def _solve_brackets(ev, bracketed, lo, hi, flo, fhi, rtol, root, seed_order=None):
    """Brent on every bracket; with ``seed_order``, neighbours narrow each other's brackets.

    Points are taken in ``seed_order`` and dealt into interleaved waves (position k goes
    to wave k mod 8). Wave 0 is solved from its grid brackets; in every later wave a
    point's predecessor in the order is solved already, and its root (extrapolated
    linearly from the two predecessors when both are known) is tried first: two batched
    evaluations at guess (1 -+ w). A sign change between them replaces the bracket by
    that sub-interval of the grid bracket, so the first crossing is kept.
    """
    def brent(members):
        if len(members) == 0:
            return

        def fvec(sub, x, base=members):
            return ev.margin(base[sub], x * x)
        root[members] = _brent_vec(fvec, lo[members], hi[members], flo[members], fhi[members],
                                   rtol)

    if seed_order is None:
        brent(bracketed)
        return
    is_b = np.zeros(len(lo), dtype=bool)
    is_b[bracketed] = True
    order = np.asarray(seed_order)
    k = np.arange(len(order))
    prev = np.concatenate([[-1], order[:-1]])
    prev2 = np.concatenate([[-1, -1], order[:-2]])
    for w in range(_WAVES):
        sel = (k % _WAVES == w) & is_b[order]
        members = order[sel]
        if w > 0 and len(members):
            p1, p2 = prev[sel], prev2[sel]
            g1 = np.where(p1 >= 0, root[np.maximum(p1, 0)], np.nan)
            g2 = np.where(p2 >= 0, root[np.maximum(p2, 0)], np.nan)
            guess = np.where(np.isfinite(g2) & np.isfinite(g1), 2.0 * g1 - g2, g1)
            jump = np.abs(guess - g1)
            width = np.maximum(1e-4 * np.abs(g1), 0.5 * jump)
            width = np.where(np.isfinite(width), width, np.inf)
            ok = np.isfinite(guess) & (guess > lo[members]) & (guess < hi[members])
            c = members[ok]
            if len(c):
                xl = np.maximum(guess[ok] - width[ok], lo[c])
                xh = np.minimum(guess[ok] + width[ok], hi[c])
                fl = ev.margin(c, xl * xl)
                fh = ev.margin(c, xh * xh)
                both = (fl < 0.0) & (fh >= 0.0)
                left = ~both & (fh < 0.0)          # root above xh
                right = ~both & (fl >= 0.0)         # a crossing below xl
                cb = c[both]
                lo[cb], flo[cb], hi[cb], fhi[cb] = xl[both], fl[both], xh[both], fh[both]
                lo[c[left]], flo[c[left]] = xh[left], fh[left]
                hi[c[right]], fhi[c[right]] = xl[right], fl[right]
        brent(members)


def _continue_to_pd_batch(P, T, idx, q, lam):
    """The per-point solver's PID continuation to k_i = 0 (paper Fig. 10b), batched.

    k_i shrinks by the factors of ``CriticalSpeedSolver._continue_to_pd`` and the
    crossing eigenvalue is followed by nearest match; the mode is static if it ends
    on the real axis (the integrator poles join at 0 when k_i = 0).
    """
    import copy
    target = np.asarray(lam, dtype=complex).copy()
    for factor in (0.3, 0.1, 0.03, 0.01, 0.0):
        Pf = copy.copy(P)
        Pf.ki = P.ki * factor
        Pf.pid = factor != 0.0
        cand = _Evaluator(Pf, T).eigs(idx, q)
        if factor == 0.0:
            cand = np.concatenate([cand, np.zeros((len(idx), 1))], axis=1)
        k = np.argmin(np.abs(cand - target[:, None]), axis=1)
        target = cand[np.arange(len(idx)), k]
    return np.array([MODE_CODE[classify_eigenvalue(t)] for t in target], dtype=np.int8)


# --------------------------------------------------------------------------
# dispatch: fast path or the per-point solver
# --------------------------------------------------------------------------
def fast_path_applies(gains, delay_samples=0) -> bool:
    """True for uniform ``Gains`` and no computation delay (what this module batches)."""
    return isinstance(gains, Gains) and not delay_samples


def result_from_critical(results) -> BatchResult:
    """Pack a list of :class:`CriticalSpeed` into a :class:`BatchResult`."""
    out = BatchResult.empty(len(results))
    for i, r in enumerate(results):
        out.critical_speed_kmh[i] = np.nan if r.critical_speed_kmh is None else r.critical_speed_kmh
        out.mode[i] = MODE_CODE[r.mode]
        if r.eigenvalue is not None:
            out.eig_real[i] = r.eigenvalue.value.real
            out.eig_imag[i] = r.eigenvalue.value.imag
        out.magnet_lock_speed_kmh[i] = (np.nan if r.magnet_lock_speed_kmh is None
                                        else r.magnet_lock_speed_kmh)
    return out
