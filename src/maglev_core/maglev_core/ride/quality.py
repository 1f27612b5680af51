"""Ride quality over an irregular guideway: frequency response, PSD, RMS, Sperling, ISO 2631.

The linear loop of Eq. (15) with the guideway r (positive down, see
:mod:`maglev_core.ride.guideway` and docs/guideway.md) as input. The gap of magnet n
is delta0 + s_n - r_n, so r and dr/dt enter exactly where s and ds/dt do:

* magnet force   dF_n = k_i,n i_n - k_c,n (s_n - r_n)   (Eq. 7 with the rail moving);
* coil           di_n/dt = k_i,n/L0 (ds_n/dt - dr_n/dt) - R/L0 i_n + u_n/L0   (Eq. 10);
* control law    u_n = kp_n (s_n - r_n) + kd_n (ds_n/dt - dr_n/dt) + ki_n xi_n,
  xi_n' = s_n - r_n (Eq. 11 on the measured gap).

For a harmonic guideway r(X) = Re(a e^{i Omega X}) at speed v, magnet n sees
r_n(t) = Re(a e^{i Omega x_n} e^{i omega t}), omega = Omega v: one input, the
profile, seen by the 16 magnets with their delays. The frequency response
H(f) maps the profile's amplitude a to the car body's vertical acceleration
(positive down) at a point x of the car body, z_c'' + x theta_c''.

Continuous loop: H = C (i omega I - A_cl)^-1 b(omega), exact.

Sampled loop (period T, zero-order hold, computation delay of d periods: the
voltage held over [t_k, t_k + T) is computed from the gaps sampled at
t_(k-d)): the steady state of a harmonic input is e^{i omega t} times a
T-periodic function. Its component at omega (the one a passenger feels; the
others lie at omega + 2 pi m/T, above the sampling rate) is computed exactly:

1. the sampled states X from the discrete loop, whose plant forcing over one
   period is (zI - Phi) P with P = (i omega I - A)^-1 E w the continuous
   particular solution (z = e^{i omega T});
2. the held voltages U = z^-d C(X), whose component at omega is
   U (1 - z^-1)/(i omega T) (the zero-order hold);
3. the plant's continuous response to that component and to the guideway:
   x = P + (i omega I - A)^-1 B u.

Ride indices (Sperling W_z, ISO 2631-1 a_w) are :mod:`maglev_core.ride.indices`; the time
response over a profile is :mod:`maglev_core.ride.time_response`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maglev_core.ride import guideway as gw
from maglev_core.blas import one_blas_thread
from maglev_core import model
from maglev_core.model.params import VehicleParams
from maglev_core.model.statespace import guideway_input_matrix, zoh
from maglev_core.ride.indices import (SPERLING_BAND_HZ, SPERLING_RECORD_S, RideIndices,
                                      iso_rms_lines, sperling_index)

#: Named points of the car body: x (m, front positive); the ends are the outermost
#: secondary-suspension points (l_c1 + l_b1, l_c4 + l_b2).
POINTS = ("centre", "front", "rear")


def point_positions(params: VehicleParams) -> dict:
    """x of the centre, front end and rear end of the car body (m)."""
    front = max(lc + lb for lc in params.l_c for lb in params.l_b)
    rear = min(lc + lb for lc in params.l_c for lb in params.l_b)
    return {"centre": 0.0, "front": float(front), "rear": float(rear)}


# --------------------------------------------------------------------------
# the loop with the guideway as input
# --------------------------------------------------------------------------
@dataclass
class GuidewayLoop:
    """Matrices of the linear loop at one speed with the guideway as input.

    Open-loop plant x' = A x + Bu u + Ew w, w = [r (16); dr/dt (16)];
    measured gap error e = [Cs x - r; Cv x - dr/dt]; per-magnet gains kp, kd, ki.
    """

    params: VehicleParams
    speed_mps: float
    equilibrium: model.Equilibrium
    A: np.ndarray
    Bu: np.ndarray
    Ew: np.ndarray
    Cs: np.ndarray
    Cv: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray
    x_n: np.ndarray

    @property
    def has_integral(self):
        return bool(np.any(self.ki != 0.0))

    def continuous_closed_loop(self):
        """(A_cl, E_cl): z' = A_cl z + E_cl w, z = [x; xi] (xi only with integral action)."""
        Kc = self.kp[:, None] * self.Cs + self.kd[:, None] * self.Cv
        A = self.A + self.Bu @ Kc
        E = self.Ew - self.Bu @ np.hstack([np.diag(self.kp), np.diag(self.kd)])
        if not self.has_integral:
            return A, E
        n = A.shape[0]
        Acl = np.zeros((n + 16, n + 16))
        Acl[:n, :n] = A
        Acl[:n, n:] = self.Bu * self.ki[None, :]
        Acl[n:, :n] = self.Cs
        Ecl = np.zeros((n + 16, 32))
        Ecl[:n] = E
        Ecl[n:, :16] = -np.eye(16)
        return Acl, Ecl

    def body_rows(self, positions, n_states):
        """C with a(x) = C z' : rows z_c'' + x theta_c'' for each x (velocity rows)."""
        C = np.zeros((len(positions), n_states))
        C[:, 1] = 1.0
        C[:, 3] = np.asarray(positions, float)
        return C


def guideway_loop(params: VehicleParams, speed_kmh: float, cl: float, cth: float, gains) -> GuidewayLoop:
    """The loop at ``speed_kmh`` under the aerodynamic load of (cl, cth).

    Raises ValueError where Eq. (14) fails (a magnet with F_m0 <= 0: no linearisation).
    """
    v = float(speed_kmh) * model.KMH
    eq = model.equilibrium(params, model.aero_load(params, v, cl, cth))
    if eq.locked:
        j, k = eq.weakest_magnet
        raise ValueError(f"magnet f{j}m{k} has no equilibrium force at {speed_kmh:g} km/h "
                         "(Eq. 14 violated): no linearisation exists")
    lg = model.loop_gains(gains)
    kp, kd, ki = (np.asarray(a, float) for a in (lg.kp, lg.kd, lg.ki))
    ss = model.state_space(params, eq, model.Gains(0.0, 0.0))
    A = np.array(ss.A[:36, :36])
    Bu = np.array(ss.B[:36, 20:36])
    Ew = guideway_input_matrix(params, eq)
    Cs, Cv = model.gap_output_matrix(params)
    return GuidewayLoop(params=params, speed_mps=v, equilibrium=eq, A=A, Bu=Bu, Ew=Ew, Cs=Cs, Cv=Cv,
                        kp=kp, kd=kd, ki=ki, x_n=gw.magnet_positions(params))


def _modal(M):
    """(lam, V, Vinv) of a diagonalisable matrix, or None if V is ill-conditioned."""
    lam, V = np.linalg.eig(M)
    if np.linalg.cond(V) > 1e10:
        return None
    return lam, V, np.linalg.inv(V)


class _Resolvent:
    """(s I - M)^-1 applied to many right-hand sides, through the modal form when it is
    well conditioned, else by direct solves."""

    def __init__(self, M):
        self.M = M
        self.modal = _modal(M)

    @property
    def eigenvalues(self):
        return self.modal[0] if self.modal is not None else np.linalg.eigvals(self.M)

    def solve(self, s, rhs):
        """x_i = (s_i I - M)^-1 rhs_i; s (nf,), rhs (nf, n) -> (nf, n)."""
        if self.modal is not None:
            lam, V, Vi = self.modal
            q = rhs @ Vi.T
            q = q / (s[:, None] - lam[None, :])
            return q @ V.T
        n = self.M.shape[0]
        mats = s[:, None, None] * np.eye(n)[None] - self.M[None]
        return np.linalg.solve(mats, rhs[..., None])[..., 0]


@dataclass(frozen=True)
class FrequencyResponse:
    """Profile -> car-body vertical acceleration, H(f) in (m/s^2)/m, at named points.

    Attributes
    ----------
    freq_hz : (nf,)
    H : dict point -> complex (nf,) (acceleration amplitude per profile amplitude)
    speed_kmh, control_rate_hz, delay_samples, stable : the loop
    """

    freq_hz: np.ndarray
    H: dict
    positions: dict
    speed_kmh: float
    control_rate_hz: float | None
    delay_samples: int
    stable: bool

    def magnitude(self, point="centre"):
        return np.abs(self.H[point])

    def plot(self, ax=None, title=None):
        from maglev_core.plot.ride import plot_frf
        return plot_frf(self, ax=ax, title=title)


def frequency_response(params: VehicleParams, speed_kmh: float, cl: float, cth: float, gains,
                       omega_spatial, control_rate_hz: float | None = None, delay_samples: int = 0,
                       points=POINTS, loop: GuidewayLoop | None = None) -> FrequencyResponse:
    """Exact FRF from the guideway profile to the car-body acceleration.

    ``omega_spatial``: spatial angular frequencies Omega (rad/m) of the profile;
    the temporal frequency is f = Omega v / (2 pi). Continuous loop unless
    ``control_rate_hz`` (zero-order hold, ``delay_samples`` periods of
    computation delay). An unstable loop has no steady state: ``stable`` is
    False and H is NaN.
    """
    loop = loop or guideway_loop(params, speed_kmh, cl, cth, gains)
    d = int(delay_samples)
    if d < 0:
        raise ValueError(f"delay_samples must be >= 0, got {delay_samples!r}")
    if d and not control_rate_hz:
        raise ValueError("a computation delay needs a control rate (sampled control)")
    Om = np.atleast_1d(np.asarray(omega_spatial, float))
    w = Om * loop.speed_mps
    s = 1j * w
    pos = point_positions(params)
    xs = [pos[p] if isinstance(p, str) else float(p) for p in points]
    names = [p if isinstance(p, str) else f"x={float(p):g}" for p in points]
    E = np.exp(1j * np.multiply.outer(Om, loop.x_n))                # (nf, 16): magnet phases
    Wv = np.hstack([E, s[:, None] * E])                              # w = [r; dr/dt]
    if not control_rate_hz:
        Acl, Ecl = loop.continuous_closed_loop()
        res = _Resolvent(Acl)
        stable = bool(np.max(res.eigenvalues.real) < 1e-7)
        if not stable:
            return _nan_frf(w, names, xs, speed_kmh, None, 0)
        z = res.solve(s, Wv @ Ecl.T)
        Cb = loop.body_rows(xs, Acl.shape[0])
        acc = s[:, None] * (z @ Cb.T)
        return FrequencyResponse(w / (2 * math.pi), {n: acc[:, i] for i, n in enumerate(names)},
                                 dict(zip(names, xs)), float(speed_kmh), None, 0, True)
    return _sampled_frf(loop, s, Wv, 1.0 / float(control_rate_hz), d, names, xs, speed_kmh, control_rate_hz)


def _nan_frf(w, names, xs, speed_kmh, rate, d):
    nan = np.full(len(w), np.nan + 0j)
    return FrequencyResponse(w / (2 * math.pi), {n: nan.copy() for n in names}, dict(zip(names, xs)),
                             float(speed_kmh), rate, d, False)


def discrete_loop(loop: GuidewayLoop, T: float, d: int):
    """Sampled closed loop zeta_{k+1} = F zeta_k (+ forcing), zeta = [x, xi, c_(k-1)..c_(k-d)].

    Returns (F, Phi, Gam, layout) with layout = (n_x, n_xi, n_p).
    """
    Phi, Gam = zoh(loop.A, loop.Bu, T)
    nx = 36
    nxi = 16 if loop.has_integral else 0
    n_p = 16 * d
    n = nx + nxi + n_p
    Kc = loop.kp[:, None] * loop.Cs + loop.kd[:, None] * loop.Cv     # (16, 36)
    F = np.zeros((n, n))
    F[:nx, :nx] = Phi
    if d == 0:
        F[:nx, :nx] += Gam @ Kc
        if nxi:
            F[:nx, nx:nx + nxi] = Gam * loop.ki[None, :]
    else:
        F[:nx, nx + nxi + 16 * (d - 1):] = Gam                        # u_k = c_(k-d)
        p1 = slice(nx + nxi, nx + nxi + 16)
        F[p1, :nx] = Kc
        if nxi:
            F[p1, nx:nx + nxi] = np.diag(loop.ki)
        for i in range(1, d):
            a = nx + nxi + 16 * i
            F[a:a + 16, a - 16:a] = np.eye(16)
    if nxi:
        F[nx:nx + nxi, :nx] = T * loop.Cs
        F[nx:nx + nxi, nx:nx + nxi] = np.eye(16)
    return F, Phi, Gam, (nx, nxi, n_p)


def _sampled_frf(loop, s, Wv, T, d, names, xs, speed_kmh, rate):
    F, Phi, Gam, (nx, nxi, n_p) = discrete_loop(loop, T, d)
    resF = _Resolvent(F)
    if not np.max(np.abs(resF.eigenvalues)) < 1.0 + 1e-9:
        return _nan_frf(s.imag, names, xs, speed_kmh, rate, d)
    resA = _Resolvent(loop.A)
    z = np.exp(s * T)
    P = resA.solve(s, Wv @ loop.Ew.T)                       # continuous particular solution
    Ws, Wd = Wv[:, :16], Wv[:, 16:]
    direct = -(Ws * loop.kp[None, :] + Wd * loop.kd[None, :])   # -(kp r + kd dr/dt) in c_k
    f = np.zeros((len(s), F.shape[0]), dtype=complex)
    f[:, :nx] = z[:, None] * P - P @ Phi.T
    if d == 0:
        f[:, :nx] += direct @ Gam.T
    else:
        f[:, nx + nxi:nx + nxi + 16] = direct
    if nxi:
        f[:, nx:nx + nxi] = -T * Ws
    Z = resF.solve(z, f)
    X = Z[:, :nx]
    Kc = loop.kp[:, None] * loop.Cs + loop.kd[:, None] * loop.Cv
    C = X @ Kc.T + direct
    if nxi:
        C = C + Z[:, nx:nx + nxi] * loop.ki[None, :]
    U = C * (z ** (-d))[:, None]
    uhat = U * ((1.0 - 1.0 / z) / (s * T))[:, None]          # zero-order hold at omega
    x = P + resA.solve(s, uhat @ loop.Bu.T)
    Cb = loop.body_rows(xs, nx)
    acc = s[:, None] * (x @ Cb.T)
    return FrequencyResponse(s.imag / (2 * math.pi), {n: acc[:, i] for i, n in enumerate(names)},
                             dict(zip(names, xs)), float(speed_kmh), float(rate), int(d), True)


# --------------------------------------------------------------------------
# ride at one speed over a spectrum or a sinusoid
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class RideAtSpeed:
    """Car-body ride over a guideway spectrum at one speed.

    Attributes
    ----------
    freq_hz : (n,) line frequencies f_i = v Omega_i / 2 pi
    psd : point -> (n,) acceleration PSD, (m/s^2)^2/Hz
    line_variance : point -> (n,) mean square of each line, (m/s^2)^2
    indices : point -> RideIndices (None where the loop is unstable)
    """

    speed_kmh: float
    freq_hz: np.ndarray
    psd: dict
    line_variance: dict
    indices: dict
    stable: bool
    control_rate_hz: float | None = None
    delay_samples: int = 0
    spectrum: str = ""
    band_m: tuple = ()

    def to_dict(self):
        d = {"speed_kmh": self.speed_kmh, "stable": self.stable}
        for p, ix in self.indices.items():
            for k, v in (ix.to_dict() if ix else {"accel_rms_mps2": None, "sperling_wz": None,
                                                  "iso_aw_mps2": None}).items():
                d[f"body_{p}_{k}"] = v
        return d

    def plot(self, ax=None, title=None):
        from maglev_core.plot.ride import plot_accel_psd
        return plot_accel_psd([self], ax=ax, title=title)


def ride_at_speed(params: VehicleParams, speed_kmh: float, cl: float, cth: float, gains,
                  spectrum: gw.Spectrum, band_m=gw.DEFAULT_BAND_M, lines: int = gw.DEFAULT_LINES,
                  scale: float = 1.0, control_rate_hz=None, delay_samples: int = 0, points=POINTS,
                  record_s: float = SPERLING_RECORD_S, _lines=None) -> RideAtSpeed:
    """Acceleration PSD, RMS, Sperling W_z and ISO a_w at one speed over a spectrum.

    The band is cut into ``lines`` log-spaced bins carrying the spectrum's exact
    variance (:func:`maglev_core.ride.guideway.spectral_lines`); the acceleration's mean
    square is sum |H(f_i)|^2 var_i (the steady state of the seeded realisations,
    whatever the seed).
    """
    v = float(speed_kmh) * model.KMH
    Om, var = _lines if _lines is not None else gw.spectral_lines(spectrum, band_m, lines, scale)
    f = Om * v / (2 * math.pi)
    try:
        loop = guideway_loop(params, speed_kmh, cl, cth, gains)
    except ValueError:
        loop = None
    # the Sperling harmonics of a record_s window, evaluated from the spectrum's density
    df = 1.0 / record_s
    fmin, fmax = v / band_m[1], v / band_m[0]
    lo, hi = max(SPERLING_BAND_HZ[0], fmin), min(SPERLING_BAND_HZ[1], fmax)
    fk = df * np.arange(max(1, math.ceil(lo / df - 1e-9)), math.floor(hi / df + 1e-9) + 1)
    Omk = 2 * math.pi * fk / v
    if loop is None:
        frf = None
    else:
        frf = frequency_response(params, speed_kmh, cl, cth, gains, np.concatenate([Om, Omk]),
                                 control_rate_hz, delay_samples, points, loop=loop)
    names = list(frf.H) if frf is not None else [p if isinstance(p, str) else f"x={p:g}" for p in points]
    if frf is None or not frf.stable:
        nan = np.full(len(f), np.nan)
        return RideAtSpeed(float(speed_kmh), f, {n: nan for n in names}, {n: nan for n in names},
                           {n: None for n in names}, False, control_rate_hz, int(delay_samples),
                           getattr(spectrum, "name", ""), tuple(band_m))
    n = len(Om)
    dens = float(scale) ** 2 * spectrum.psd(Omk) * 2 * math.pi / v           # m^2/Hz at f_k
    # PSD of each line: its variance over its bin width in f
    edges = np.geomspace(*gw.band_to_omega(band_m), n + 1) * v / (2 * math.pi)
    width = np.diff(edges)
    psd, lv, ix = {}, {}, {}
    for name in names:
        H = frf.H[name]
        g2 = np.abs(H[:n]) ** 2
        lv[name] = g2 * var
        psd[name] = lv[name] / width
        Sk = np.abs(H[n:]) ** 2 * dens
        wz = sperling_index(fk, np.sqrt(2.0 * Sk * df)) if len(fk) else 0.0
        ix[name] = RideIndices(float(math.sqrt(np.sum(lv[name]))), wz, iso_rms_lines(f, lv[name]))
    return RideAtSpeed(float(speed_kmh), f, psd, lv, ix, True, control_rate_hz, int(delay_samples),
                       getattr(spectrum, "name", ""), tuple(band_m))


@dataclass(frozen=True)
class SineRide:
    """Steady state over one guideway sinusoid: acceleration amplitudes at the points."""

    speed_kmh: float
    wavelength_m: float
    amplitude_m: float
    freq_hz: float
    accel_amplitude_mps2: dict
    indices: dict
    stable: bool
    control_rate_hz: float | None = None
    delay_samples: int = 0

    def to_dict(self):
        d = {"speed_kmh": self.speed_kmh, "wavelength_m": self.wavelength_m, "amplitude_m": self.amplitude_m,
             "frequency_hz": self.freq_hz, "stable": self.stable}
        for p, a in self.accel_amplitude_mps2.items():
            d[f"body_{p}_accel_amplitude_mps2"] = a
            ix = self.indices.get(p)
            if ix:
                d[f"body_{p}_sperling_wz"] = ix.sperling_wz
                d[f"body_{p}_iso_aw_mps2"] = ix.iso_aw_mps2
        return d


def sine_ride(params: VehicleParams, speed_kmh: float, cl: float, cth: float, gains, wavelength_m: float,
              amplitude_m: float, control_rate_hz=None, delay_samples: int = 0, points=POINTS) -> SineRide:
    """Steady-state car-body acceleration over r(X) = a cos(2 pi X / lambda)."""
    Om = 2 * math.pi / float(wavelength_m)
    frf = frequency_response(params, speed_kmh, cl, cth, gains, [Om], control_rate_hz, delay_samples, points)
    f = float(frf.freq_hz[0])
    amps, ix = {}, {}
    for p, H in frf.H.items():
        A = float(abs(H[0]) * abs(amplitude_m)) if frf.stable else None
        amps[p] = A
        ix[p] = None if A is None else RideIndices(A / math.sqrt(2), sperling_index([f], [A]),
                                                   iso_rms_lines([f], [A * A / 2]))
    return SineRide(float(speed_kmh), float(wavelength_m), float(amplitude_m), f, amps, ix, frf.stable,
                    control_rate_hz, int(delay_samples))


@dataclass(frozen=True)
class RideTable:
    """Ride over a range of speeds, beside the critical speed.

    rows : RideAtSpeed per speed; critical : the CriticalSpeedResult of the loop
    """

    rows: list
    critical: object
    cl: float
    cth: float
    gains: object
    spectrum: str
    band_m: tuple
    control_rate_hz: float | None
    delay_samples: int

    @property
    def critical_speed_kmh(self):
        return getattr(self.critical, "critical_speed_kmh", None)

    def to_rows(self):
        return [r.to_dict() for r in self.rows]

    def to_dict(self):
        return {"cl": self.cl, "cth": self.cth, "gains": _gains_dict(self.gains), "spectrum": self.spectrum,
                "band_m": list(self.band_m), "control_rate_hz": self.control_rate_hz,
                "delay_samples": self.delay_samples, "critical_speed_kmh": self.critical_speed_kmh,
                "critical_mode": getattr(self.critical, "mode", None), "rows": self.to_rows()}

    def plot(self, ax=None, title=None, point="centre"):
        from maglev_core.plot.ride import plot_wz_vs_speed
        return plot_wz_vs_speed(self, ax=ax, title=title, point=point)

    def plot_psd(self, ax=None, title=None, point="centre", speeds=None):
        from maglev_core.plot.ride import plot_accel_psd
        rows = [r for r in self.rows if r.stable]
        if speeds is not None:
            rows = [r for r in rows if any(abs(r.speed_kmh - s) < 1e-9 for s in speeds)]
        elif len(rows) > 5:
            idx = np.linspace(0, len(rows) - 1, 5).round().astype(int)
            rows = [rows[i] for i in idx]
        return plot_accel_psd(rows, ax=ax, title=title, point=point)


def _gains_dict(g):
    if hasattr(g, "to_dict"):
        return g.to_dict()
    return {"kp": g.kp, "kd": g.kd, "ki": g.ki}


def ride_table(params: VehicleParams, speeds_kmh, cl: float, cth: float, gains, spectrum: gw.Spectrum,
               band_m=gw.DEFAULT_BAND_M, lines: int = gw.DEFAULT_LINES, scale: float = 1.0,
               control_rate_hz=None, delay_samples: int = 0, points=POINTS,
               record_s: float = SPERLING_RECORD_S, with_critical: bool = True) -> RideTable:
    """:func:`ride_at_speed` at each speed, and the loop's critical speed.

    BLAS runs single-threaded meanwhile (``threadpoolctl``, when installed): the matrices
    are small (36 to 100 states), and threads only cost time, the more so on a busy machine.
    """
    lines_ = gw.spectral_lines(spectrum, band_m, lines, scale)
    with one_blas_thread():
        rows = [ride_at_speed(params, s, cl, cth, gains, spectrum, band_m, lines, scale, control_rate_hz,
                              delay_samples, points, record_s, _lines=lines_) for s in speeds_kmh]
        crit = critical_speed(params, cl, cth, gains, control_rate_hz, delay_samples) if with_critical else None
    return RideTable(rows, crit, cl, cth, gains, getattr(spectrum, "name", ""), tuple(band_m),
                     control_rate_hz, int(delay_samples))



def critical_speed(params, cl, cth, gains, control_rate_hz=None, delay_samples=0):
    """The loop's critical speed (:class:`maglev_core.analysis.search.CriticalSpeedSolver`)."""
    from maglev_core.analysis.search import CriticalSpeedSolver
    solver = CriticalSpeedSolver(params)
    if delay_samples:
        return solver.critical_speed(cl, cth, gains, control_rate_hz, delay_samples=delay_samples)
    return solver.critical_speed(cl, cth, gains, control_rate_hz)
