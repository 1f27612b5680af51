"""Parameter studies: critical speed versus a gain, eigenvalue loci versus speed,
and the paper's Tables 1 and 2.

Results are small data objects with ``to_rows()`` (for CSV/JSON) and a
``plot()`` that draws with matplotlib (imported only when plotting).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maglev_core import model
from maglev_core.model import Gains
from maglev_core.model.params import VehicleParams
from maglev_core.modes import DYNAMIC, MAGNET_LOCK, STABLE, STATIC
from maglev_core.analysis.eigen import eigen_analysis
from maglev_core.analysis.search import CriticalSpeedSolver

#: Gain sets of the paper's tables: (kp, kd).
PAPER_GAIN_SETS = ((1800.0, 200.0), (1400.0, 160.0))
#: Table 1 lift coefficients (upward and downward).
TABLE1_CL = tuple(round(0.4 + 0.2 * i, 1) for i in range(8))
#: Table 2 pitching-moment coefficients (positive and negative).
TABLE2_CTH = tuple(round(0.3 + 0.1 * i, 1) for i in range(16))

SWEEP_PARAMETERS = ("kp", "kd", "ki", "control_rate_hz", "delay_samples")


# --------------------------------------------------------------------------
# critical speed versus one parameter
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepResult:
    """Critical speed versus one control parameter (paper Figs. 11-15, 19).

    ``parameter`` is ``kp``, ``kd``, ``ki``, ``control_rate_hz`` or ``delay_samples``.
    """

    parameter: str
    values: tuple
    results: tuple  # of CriticalSpeed

    def to_rows(self) -> list:
        rows = []
        for v, r in zip(self.values, self.results):
            d = r.to_dict()
            d.pop("eigenvalue")
            f = getattr(r, "frequency_hz", None) if not hasattr(r.eigenvalue, "frequency_hz") else (
                r.eigenvalue.frequency_hz)
            rows.append({self.parameter: v, **d, "frequency_hz": f})
        return rows

    def plot(self, ax=None, title=None):
        from maglev_core.plot.figures import plot_sweep
        return plot_sweep(self, ax=ax, title=title)


def with_gain(gains, name: str, value: float):
    """``gains`` with gain ``name`` (kp, kd or ki) set to ``value`` on every magnet."""
    g = model.simplify_gains(gains)
    if isinstance(g, Gains):
        return Gains(**{**{"kp": g.kp, "kd": g.kd, "ki": g.ki}, name: float(value)})
    vals = {"kp": g.kp, "kd": g.kd, "ki": g.ki}
    vals[name] = (float(value),) * model.N_MAGNETS
    return model.simplify_gains(model.LoopGains(**vals))


def critical_speed_sweep(params: VehicleParams, parameter: str, values, cl: float, cth: float,
                         gains, control_rate_hz=None,
                         solver: CriticalSpeedSolver | None = None,
                         delay_samples: int = 0, train=None) -> SweepResult:
    """Critical speed for each value of ``parameter`` with the others fixed.

    A gain sweep sets that gain on every magnet (per-frame gains keep their other gains).
    ``train`` (a :class:`maglev_core.model.train.Train`): the train's critical speed
    (:func:`maglev_core.analysis.train.train_critical_speed`) instead of one car's (cl, cth).
    """
    if parameter not in SWEEP_PARAMETERS:
        raise ValueError(f"cannot sweep {parameter!r}; choose one of {', '.join(SWEEP_PARAMETERS)}")
    solver = solver or CriticalSpeedSolver(params)
    results = []
    for v in values:
        v = float(v)
        g, rate, d = gains, control_rate_hz, delay_samples
        if parameter == "control_rate_hz":
            rate = v
        elif parameter == "delay_samples":
            if v != int(v) or v < 0:
                raise ValueError(f"delay_samples must be whole numbers >= 0, got {v:g}")
            d = int(v)
        else:
            g = with_gain(gains, parameter, v)
        if train is not None:
            from maglev_core.analysis.train import train_critical_speed
            results.append(train_critical_speed(params, train, g, rate, d, solver.max_speed_kmh))
        else:
            results.append(solver.critical_speed(cl, cth, g, rate, d))
    return SweepResult(parameter, tuple(float(v) for v in values), tuple(results))


# --------------------------------------------------------------------------
# eigenvalues versus speed
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class LocusResult:
    """Closed-loop eigenvalues at each speed (paper Figs. 2, 7-9, 16-18).

    Attributes
    ----------
    speeds_kmh : (n,)
    eigenvalues : (n, m) complex, s-plane (continuous equivalents if sampled);
        structural modes left out; NaN past a magnet lock
    min_magnet_force : (n,) smallest equilibrium magnet force, N
    """

    speeds_kmh: np.ndarray
    eigenvalues: np.ndarray
    min_magnet_force: np.ndarray
    cl: float
    cth: float
    gains: object
    control_rate_hz: float | None
    delay_samples: int = 0
    #: a train's cars ((C_L, C_theta) each, car 1 leading; cl, cth are then the front car's)
    cars: tuple | None = None

    @property
    def largest_real_part(self) -> np.ndarray:
        """Largest real part at each speed, 1/s (paper Fig. 2)."""
        with np.errstate(invalid="ignore"):
            return np.nanmax(self.eigenvalues.real, axis=1) if self.eigenvalues.size else np.array([])

    def to_rows(self) -> list:
        rows = []
        for v, lam, f in zip(self.speeds_kmh, self.eigenvalues, self.min_magnet_force):
            for n, l in enumerate(lam):
                rows.append({"speed_kmh": float(v), "index": n, "real": float(l.real),
                             "imag": float(l.imag), "min_magnet_force_n": float(f)})
        return rows

    def plot(self, kind: str = "locus", ax=None, title=None):
        """``kind='locus'``: root locus coloured by speed; ``'max_real'``: Fig. 2."""
        from maglev_core.plot.figures import plot_locus
        return plot_locus(self, kind=kind, ax=ax, title=title)


def eigenvalue_locus(params: VehicleParams, speeds_kmh, cl: float, cth: float, gains,
                     control_rate_hz=None, delay_samples: int = 0) -> LocusResult:
    """Eigenvalues of the closed loop at each speed (km/h)."""
    speeds = np.asarray(speeds_kmh, dtype=float)
    T = 1.0 / control_rate_hz if control_rate_hz else None
    rows, fmin = [], []
    n_eig = None
    for v in speeds:
        eq = model.equilibrium(params, model.aero_load(params, v * model.KMH, cl, cth))
        fmin.append(eq.min_force)
        if eq.locked:
            rows.append(None)
            continue
        lam = eigen_analysis(params, eq, gains, T, delay_samples).eigenvalues
        order = np.lexsort((lam.imag, lam.real))
        rows.append(lam[order])
        n_eig = len(lam)
    n_eig = n_eig or 0
    eig = np.full((len(speeds), n_eig), np.nan, dtype=complex)
    for i, r in enumerate(rows):
        if r is not None:
            eig[i] = r
    return LocusResult(speeds, eig, np.array(fmin), cl, cth, gains, control_rate_hz or None,
                       int(delay_samples))


def train_locus(params: VehicleParams, train, speeds_kmh, gains, control_rate_hz=None,
                delay_samples: int = 0):
    """The train loop's eigenvalues (structural modes left out; s-plane, continuous equivalents
    when sampled) at each speed, and the smallest equilibrium magnet force over all cars: a
    :class:`LocusResult` with ``cars`` set (NaN past a magnet lock); ``train`` a
    :class:`maglev_core.model.train.Train`."""
    from maglev_core.analysis.train import TrainLoop
    loop = TrainLoop(params, train, gains, control_rate_hz, delay_samples)
    rate = loop.rate
    speeds = np.asarray(speeds_kmh, dtype=float)
    rows, fmin = [], []
    for v in speeds:
        eqs = [model.equilibrium(params, ld) for ld in train.loads(params, float(v) * model.KMH)]
        fmin.append(min(eq.min_force for eq in eqs))
        if any(eq.locked for eq in eqs):
            rows.append(None)
            continue
        ev = np.linalg.eigvals(loop.matrix(float(v)))
        if rate:
            with np.errstate(divide="ignore"):
                ev = np.log(ev.astype(complex)) * rate
        rows.append(ev[np.lexsort((ev.imag, ev.real))])
    n = max((len(r) for r in rows if r is not None), default=0)
    eig = np.full((len(speeds), n), np.nan, dtype=complex)
    for i, r in enumerate(rows):
        if r is not None:
            eig[i] = r
    (cl, cth) = train.cars[0]
    from maglev_core.model.train import car_gains
    return LocusResult(speeds, eig, np.array(fmin), cl, cth, car_gains(gains, train.n_cars)[0], rate, loop.delay,
                       cars=tuple(train.cars))


# --------------------------------------------------------------------------
# the paper's tables
# --------------------------------------------------------------------------
def paper_tables(params: VehicleParams, control_rate_hz=None,
                 solver: CriticalSpeedSolver | None = None) -> list:
    """Every entry of Tables 1 and 2: list of :class:`CriticalSpeed`.

    Table 1: C_L = +-0.4 ... +-1.8 (step 0.2), C_theta = 0; Table 2:
    C_theta = +-0.3 ... +-1.8 (step 0.1), C_L = 0; both gain sets each.
    Downward lift and negative moment are negative coefficients.
    """
    solver = solver or CriticalSpeedSolver(params)
    out = []
    for sign in (1.0, -1.0):
        for c in TABLE1_CL:
            for kp, kd in PAPER_GAIN_SETS:
                out.append(("table1", solver.critical_speed(sign * c, 0.0, Gains(kp, kd), control_rate_hz)))
    for sign in (1.0, -1.0):
        for c in TABLE2_CTH:
            for kp, kd in PAPER_GAIN_SETS:
                out.append(("table2", solver.critical_speed(0.0, sign * c, Gains(kp, kd), control_rate_hz)))
    return out


def table_rows(entries) -> list:
    """JSON rows: cl, cth, kp, kd, critical_speed_kmh, mode (+ table, criterion)."""
    rows = []
    for table, r in entries:
        rows.append({"table": table, "cl": r.cl, "cth": r.cth, "kp": r.gains.kp, "kd": r.gains.kd,
                     "critical_speed_kmh": (None if r.critical_speed_kmh is None
                                            else round(r.critical_speed_kmh, 3)),
                     "mode": r.mode, "criterion": r.criterion})
    return rows


def format_tables(entries) -> str:
    """The two tables laid out as in the paper, with the failure mode of each entry."""
    abbrev = {DYNAMIC: "dyn", STATIC: "sta", MAGNET_LOCK: "lock", STABLE: "-"}
    by = {}
    for table, r in entries:
        by[(table, r.cl, r.cth, r.gains.kp, r.gains.kd)] = r

    def cell(r):
        if r.critical_speed_kmh is None:
            return f"{'>' + format(r.max_speed_kmh, '.0f'):>8} {abbrev[r.mode]:<4}"
        return f"{r.critical_speed_kmh:8.1f} {abbrev[r.mode]:<4}"

    lines = ["Table 1 - critical speed (km/h) under different lift coefficients (C_theta = 0)",
             f"{'C_L':>5} | {'upward lift':^27} | {'downward lift':^27}",
             f"{'':>5} | {'kp1800 kd200':>13} {'kp1400 kd160':>13} | {'kp1800 kd200':>13} {'kp1400 kd160':>13}"]
    for c in TABLE1_CL:
        cells = [cell(by[("table1", s * c, 0.0, kp, kd)]) for s in (1.0, -1.0) for kp, kd in PAPER_GAIN_SETS]
        lines.append(f"{c:5.1f} | {cells[0]} {cells[1]} | {cells[2]} {cells[3]}")
    lines += ["", "Table 2 - critical speed (km/h) under different pitching coefficients (C_L = 0)",
              f"{'C_th':>5} | {'positive moment':^27} | {'negative moment':^27}",
              f"{'':>5} | {'kp1800 kd200':>13} {'kp1400 kd160':>13} | {'kp1800 kd200':>13} {'kp1400 kd160':>13}"]
    for c in TABLE2_CTH:
        cells = [cell(by[("table2", 0.0, s * c, kp, kd)]) for s in (1.0, -1.0) for kp, kd in PAPER_GAIN_SETS]
        lines.append(f"{c:5.1f} | {cells[0]} {cells[1]} | {cells[2]} {cells[3]}")
    lines += ["", "modes: dyn = dynamic instability (complex pair), sta = static instability "
              "(real eigenvalue), lock = magnet lock (F_m0 <= 0, Eq. 14)"]
    return "\n".join(lines)
