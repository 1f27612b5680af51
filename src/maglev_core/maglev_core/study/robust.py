"""Robust critical speed: the critical speed of an uncertain vehicle.

An *uncertainty file* (:mod:`maglev_core.study.uncertainty`; YAML, see
``config/uncertainty_tr08.yaml``) gives the nominal
configuration (load coefficients, gains, control rate, an operating speed) and a
distribution with bounds for each uncertain parameter: vehicle, magnet and aero
entries keyed as in the vehicle file (``car_body_mass``, ``coil_resistance``, ...),
control gains ``kp, kd, ki`` and aerodynamic coefficients ``cl, cth``.

:func:`robust_study` returns a :class:`RobustResult`:

* the Monte-Carlo distribution of the critical speed and its failure mode
  (quantiles, CDF), the probability of failing below the operating speed with a
  95 % Clopper-Pearson interval, per failure mode;
* Sobol first- and total-order indices (SALib, Saltelli design on the same
  distributions);
* local elasticities d ln v*/d ln p at the nominal point from the eigenvalue
  derivative (left/right eigenvectors of the crossing eigenvalue), with central
  finite differences of the full search beside them as a check.

Reproducible: sample i uses ``SeedSequence(seed, spawn_key=(i,))``, and the Sobol
design is a scrambled Sobol sequence seeded by ``seed``; nothing depends on the
engine or the chunking.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from maglev_core import model
from maglev_core.analysis import batch
from maglev_core.modes import MODES
from maglev_core.model import KMH, Gains
from maglev_core.model.params import VehicleParams
from maglev_core.modes import MAGNET_LOCK, STABLE
from maglev_core.analysis.search import CriticalSpeedSolver
from maglev_core.errors import UncertaintyError  # noqa: F401 (raised here; importable from here)
# what the study samples: the uncertainty file's parameters (maglev_core.study.uncertainty)
from maglev_core.study.uncertainty import VEHICLE_KEYS, UncertaintySpec




# --------------------------------------------------------------------------
# sampling and evaluation
# --------------------------------------------------------------------------
def unit_samples(seed: int, start: int, stop: int, dim: int) -> np.ndarray:
    """Uniform (0, 1) numbers of samples start..stop-1; row i from SeedSequence(seed, spawn_key=(i,))."""
    out = np.empty((stop - start, dim))
    for r, i in enumerate(range(start, stop)):
        out[r] = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,))).random(dim)
    return out


def apply_values(params: VehicleParams, spec: UncertaintySpec, names, row):
    """(VehicleParams, cl, cth, kp, kd, ki) of one sample."""
    vehicle = {}
    cfg = {"cl": spec.cl, "cth": spec.cth, "kp": spec.kp, "kd": spec.kd, "ki": spec.ki}
    for k, v in zip(names, row):
        if k in VEHICLE_KEYS:
            vehicle[VEHICLE_KEYS[k]] = float(v)
        else:
            cfg[k] = float(v)
    p = replace(params, **vehicle) if vehicle else params
    return p, cfg["cl"], cfg["cth"], cfg["kp"], cfg["kd"], cfg["ki"]


def evaluate_values(params, spec, names, values):
    """Critical speed (NaN: stable to the max speed) and mode code of each row of values."""
    n = len(values)
    if n == 0:
        return np.zeros(0), np.zeros(0, dtype=np.int8)
    plist, cl, cth, kp, kd, ki = [], [], [], [], [], []
    for row in values:
        p, a, b, c, d, e = apply_values(params, spec, names, row)
        plist.append(p)
        cl.append(a)
        cth.append(b)
        kp.append(c)
        kd.append(d)
        ki.append(e)
    r = batch.solve_batch(plist, np.array(cl), np.array(cth), np.array(kp), np.array(kd),
                              np.array(ki), spec.control_rate_hz, max_speed_kmh=spec.max_speed_kmh)
    return r.critical_speed_kmh, r.mode


def _robust_chunk(params, spec, kind, start, stop, values):
    """Worker task: a chunk of Monte-Carlo samples (``values`` is the seed: drawn here from
    their indices) or of Sobol rows (``values`` are the rows)."""
    import time
    c0 = time.process_time()
    names = spec.names
    if kind == "mc":
        u = unit_samples(int(values), start, stop, len(names))
        vals = np.column_stack([p.ppf(u[:, j]) for j, p in enumerate(spec.parameters)])
    else:
        vals = values
    v, m = evaluate_values(params, spec, names, vals)
    return {"start": start, "v": v, "mode": m, "values": vals,
            "cpu_s": np.float64(time.process_time() - c0)}


# --------------------------------------------------------------------------
# local sensitivities
# --------------------------------------------------------------------------
def _config_matrix(params, spec, overrides, q):
    """Closed-loop matrix (continuous, or the sampled transition matrix) at pressure q."""
    names = list(overrides)
    p, cl, cth, kp, kd, ki = apply_values(params, spec, names, [overrides[k] for k in names])
    P = batch._Plant([p], np.array([cl]), np.array([cth]), kp, kd, ki)
    idx = np.array([0])
    if spec.control_rate_hz is None:
        return P.continuous(idx, np.array([q]))[0]
    return P.discrete(idx, np.array([q]), 1.0 / spec.control_rate_hz)[0]


def elasticity_keys(spec: UncertaintySpec):
    """Every vehicle-file scalar key plus kp, kd (ki, cl, cth when nonzero)."""
    keys = [k for k in VEHICLE_KEYS]
    keys += ["kp", "kd"] + [k for k in ("ki", "cl", "cth") if getattr(spec, k) != 0.0]
    return keys


def local_elasticities(params: VehicleParams, spec: UncertaintySpec, keys=None, fd_step=1e-4,
                       check=True):
    """d ln v* / d ln p at the nominal point.

    From the eigenvalue derivative: with right/left eigenvectors (v, w) of the crossing
    eigenvalue at the critical dynamic pressure q*, d lambda = w^H dM v / (w^H v) (dM by a
    central difference of the closed-loop matrix); the crossing condition Re lambda = 0
    (|z| = 1 sampled) gives dq*/dp = -(dRe/dp)/(dRe/dq), and v* = sqrt(2 q*/rho). For
    magnet lock q* = W / max a_jk (Eq. 14) is differentiated in closed form.

    Returns ``(elasticities, fd, info)``; ``fd`` are central finite differences of the full
    search (relative step 1e-3) when ``check``, else None.
    """
    from scipy.linalg import eig
    keys = list(keys or elasticity_keys(spec))
    solver = CriticalSpeedSolver(params, max_speed_kmh=spec.max_speed_kmh)
    g = Gains(spec.kp, spec.kd, spec.ki)
    r0 = solver.critical_speed(spec.cl, spec.cth, g, spec.control_rate_hz)
    info = {"critical_speed_kmh": r0.critical_speed_kmh, "mode": r0.mode}
    nominal = {k: spec.nominal_value(params, k) for k in keys}
    el = {}
    if r0.critical_speed_kmh is None or r0.critical_speed_kmh == 0.0:
        el = {k: None for k in keys}
    elif r0.mode == MAGNET_LOCK:
        def ln_v(ov):
            p, cl, cth, *_ = apply_values(params, spec, list(ov), list(ov.values()))
            a = model.magnet_load_slope(p, cl, cth)
            return 0.5 * (math.log(2.0 * p.static_magnet_load / float(np.max(a))) - math.log(p.rho))
        for k in keys:
            x = nominal[k]
            h = 1e-6
            el[k] = (ln_v({k: x * (1 + h)}) - ln_v({k: x * (1 - h)})) / (2 * h)
        info["method"] = "closed form of Eq. (14): v_lock = sqrt(2 W / (rho max a_jk))"
    else:
        rho = params.rho
        q0 = 0.5 * rho * (r0.critical_speed_kmh * KMH) ** 2
        T = None if spec.control_rate_hz is None else 1.0 / spec.control_rate_hz
        M0 = _config_matrix(params, spec, {}, q0)
        lam, W, V = eig(M0, left=True, right=True)
        if T is None:
            i = int(np.argmax(lam.real))
        else:
            i = int(np.argmax(np.abs(lam)))
        v, w, l0 = V[:, i], W[:, i], lam[i]
        den = np.vdot(w, v)

        def d_re(dM):
            dl = np.vdot(w, dM @ v) / den
            return float(dl.real) if T is None else float((dl / l0).real) / T

        hq = 1e-6 * q0
        g_q = d_re((_config_matrix(params, spec, {}, q0 + hq)
                    - _config_matrix(params, spec, {}, q0 - hq)) / (2 * hq))
        for k in keys:
            x = nominal[k]
            h = 1e-6 * abs(x)
            dM = (_config_matrix(params, spec, {k: x + h}, q0)
                  - _config_matrix(params, spec, {k: x - h}, q0)) / (2 * h)
            dq = -d_re(dM) / g_q
            el[k] = 0.5 * x * dq / q0 - (0.5 if k == "air_density" else 0.0)
        info["method"] = ("eigenvalue derivative of the crossing eigenvalue "
                          f"({r0.eigenvalue.frequency_hz:.3f} Hz) at q* = {q0:.1f} Pa")
    fd = None
    if check:
        fd = {}
        for k in keys:
            x = nominal[k]
            vs = []
            for s in (1 + 1e-3, 1 - 1e-3):
                p, cl, cth, kp, kd, ki = apply_values(params, spec, [k], [x * s])
                rr = CriticalSpeedSolver(p, rtol=1e-10, max_speed_kmh=spec.max_speed_kmh).critical_speed(
                    cl, cth, Gains(kp, kd, ki), spec.control_rate_hz)
                vs.append(rr.critical_speed_kmh)
            fd[k] = (None if None in vs or 0.0 in vs
                     else (math.log(vs[0]) - math.log(vs[1])) / (math.log(1 + 1e-3) - math.log(1 - 1e-3)))
    return el, fd, info


# --------------------------------------------------------------------------
# statistics
# --------------------------------------------------------------------------
def clopper_pearson(k: int, n: int, conf=0.95):
    """Exact binomial confidence interval for k successes in n trials."""
    from scipy.stats import beta
    a = 1.0 - conf
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


QUANTILES = (0.01, 0.05, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95, 0.99)


@dataclass
class RobustResult:
    """Outcome of a robust study (see :func:`robust_study`)."""

    spec: UncertaintySpec
    samples: np.ndarray               # (N, D) parameter values
    critical_speed_kmh: np.ndarray    # (N,) NaN: stable up to max_speed_kmh
    mode: np.ndarray                  # (N,) mode names
    seed: int
    nominal: dict
    elasticities: dict
    elasticities_fd: dict | None
    sobol: dict | None
    info: dict = field(default_factory=dict)

    @property
    def max_speed_kmh(self):
        return self.spec.max_speed_kmh

    @property
    def operating_speed_kmh(self):
        return self.spec.operating_speed_kmh

    def quantiles(self) -> dict:
        v = np.where(np.isnan(self.critical_speed_kmh), np.inf, self.critical_speed_kmh)
        out = {}
        for q in QUANTILES:
            x = float(np.quantile(v, q, method="linear")) if len(v) else math.nan
            out[f"{q:g}"] = None if not math.isfinite(x) else x
        return out

    def failure_probability(self, speed_kmh=None, conf=0.95) -> dict:
        """P(critical speed < v_op) overall and per failure mode, with Clopper-Pearson intervals."""
        v_op = speed_kmh if speed_kmh is not None else self.operating_speed_kmh
        if v_op is None:
            return {}
        n = len(self.critical_speed_kmh)
        fails = ~np.isnan(self.critical_speed_kmh) & (self.critical_speed_kmh < v_op)
        out = {}
        for name, sel in [("all", fails)] + [(m, fails & (self.mode == m)) for m in MODES if m != STABLE]:
            k = int(sel.sum())
            lo, hi = clopper_pearson(k, n, conf)
            out[name] = {"p": k / n if n else math.nan, "ci95": [lo, hi], "count": k}
        return out

    def mode_fractions(self) -> dict:
        n = len(self.mode)
        return {m: float(np.mean(self.mode == m)) if n else 0.0 for m in MODES}

    def to_dict(self) -> dict:
        v = self.critical_speed_kmh
        fin = v[np.isfinite(v)]
        d = {
            "uncertainty_file": self.spec.source,
            "samples": int(len(v)),
            "seed": self.seed,
            "nominal": self.nominal,
            "operating_speed_kmh": self.operating_speed_kmh,
            "parameters": {p.key: p.to_dict() for p in self.spec.parameters},
            "critical_speed_kmh": {
                "mean": float(np.mean(fin)) if len(fin) else None,
                "std": float(np.std(fin, ddof=1)) if len(fin) > 1 else None,
                "min": float(np.min(fin)) if len(fin) else None,
                "max": float(np.max(fin)) if len(fin) else None,
                "stable_fraction": float(np.mean(np.isnan(v))) if len(v) else None,
                "quantiles": self.quantiles(),
            },
            "mode_fractions": self.mode_fractions(),
            "failure_probability": self.failure_probability(),
            "elasticities": self.elasticities,
            "elasticities_fd": self.elasticities_fd,
            "sobol": self.sobol,
            "info": self.info,
        }
        return d

    def to_rows(self) -> list:
        names = self.spec.names
        return [{"sample": i, **{k: float(x) for k, x in zip(names, row)},
                 "critical_speed_kmh": None if np.isnan(v) else float(v), "mode": str(m)}
                for i, (row, v, m) in enumerate(zip(self.samples, self.critical_speed_kmh, self.mode))]

    def plot(self, kind="cdf", ax=None, title=None):
        """``cdf`` (default), ``hist``, ``sobol`` (bars of S1/ST) or ``tornado`` (elasticities)."""
        from maglev_core.plot.study import plot_robust
        return plot_robust(self, kind=kind, ax=ax, title=title)


def default_sobol_base(n_samples: int, dim: int) -> int:
    """A power of two near n_samples / (4 (D + 2)), at least 64: the Sobol design costs about a
    quarter of the Monte-Carlo sample."""
    target = max(64, n_samples / (4.0 * (dim + 2)))
    return int(2 ** math.floor(math.log2(target)))


#: the most memory a study's results may take (the samples, their critical speeds and modes
#: are kept for the quantiles and the plots): a larger study is refused before it starts
MAX_STUDY_BYTES = 4 * 1024 ** 3


def study_bytes(samples: int, dims: int, sobol_base=None) -> int:
    """The memory a study's results take, bytes: the Monte-Carlo values (dims + 2 numbers a
    sample, and the task list), and the Sobol rows when asked (``sobol_base`` B: B (2 D + 2))."""
    mc = int(samples) * (int(dims) + 3) * 8
    sob = int(sobol_base or 0) * (2 * int(dims) + 2) * (int(dims) + 2) * 8
    return mc + sob


def robust_study(params: VehicleParams, spec: UncertaintySpec, samples: int, seed: int = 0,
                 engine=None, chunk_size=None, sobol_base=None, sobol=True, local=True,
                 progress=None, partial_dir=None) -> RobustResult:
    """Monte-Carlo, Sobol and local sensitivities of the critical speed (see module doc)."""
    from maglev_core.study.engine import LocalEngine, progress_bar, require
    if samples < 2:
        raise ValueError(f"samples must be at least 2, got {samples}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    names = spec.names
    D = len(names)
    need = study_bytes(samples, D, sobol_base if sobol else 0)
    if need > MAX_STUDY_BYTES:
        raise UncertaintyError(f"{samples} samples of {D} parameters would hold about {need / 1e9:.1f} GB "
                               f"of results in memory (at most {MAX_STUDY_BYTES / 1e9:.1f} GB): take fewer "
                               "samples (the estimate of a quantile converges as 1/sqrt(samples))")
    own = engine is None
    engine = engine or LocalEngine()
    try:
        tasks = []
        cs = int(chunk_size or min(1000, max(100, math.ceil(samples / (4 * engine.workers)))))
        for s in range(0, samples, cs):
            tasks.append(("mc", s, min(s + cs, samples), seed))
        sob_vals = None
        if sobol:
            require("SALib", "study")
            from SALib.sample import sobol as sobol_sample
            B = int(sobol_base or default_sobol_base(samples, D))
            problem = {"num_vars": D, "names": list(names), "bounds": [[0.0, 1.0]] * D}
            import warnings
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                U = sobol_sample.sample(problem, B, calc_second_order=False, scramble=True, seed=seed)
            sob_vals = np.column_stack([p.ppf(U[:, j]) for j, p in enumerate(spec.parameters)])
            for s in range(0, len(sob_vals), cs):
                tasks.append(("sobol", s, min(s + cs, len(sob_vals)), sob_vals[s:s + cs]))
        store = None
        done = {}
        if partial_dir:
            import hashlib
            import json as _json
            from maglev_core.study.maps import _PartialStore
            key = hashlib.sha256(_json.dumps({"spec": repr(spec), "params": repr(params), "n": samples,
                                              "seed": seed, "cs": cs, "sobol": sobol_base if sobol else None,
                                              "kinds": [t[:3] for t in tasks]}).encode()).hexdigest()[:16]
            store = _PartialStore(partial_dir, key, len(tasks))
            done = store.load()
        todo = [(k, (params, spec, t[0], t[1], t[2], t[3])) for k, t in enumerate(tasks) if k not in done]
        total = samples + (0 if sob_vals is None else len(sob_vals))
        bar = progress_bar(total, "robust", progress)
        bar.update(sum(len(done[k]["v"]) for k in done))
        for k, res in engine.run(_robust_chunk, todo):
            done[k] = res
            if store:
                store.save(k, res)
            bar.update(len(res["v"]))
        bar.close()
        v = np.full(samples, np.nan)
        m = np.zeros(samples, dtype=np.int8)
        vals = np.zeros((samples, D))
        yS = None if sob_vals is None else np.full(len(sob_vals), np.nan)
        for k, t in enumerate(tasks):
            res = done[k]
            sl = slice(t[1], t[2])
            if t[0] == "mc":
                v[sl], m[sl], vals[sl] = res["v"], res["mode"], res["values"]
            else:
                yS[sl] = res["v"]
        sob = None
        if sob_vals is not None:
            from SALib.analyze import sobol as sobol_analyze
            Y = np.where(np.isnan(yS), spec.max_speed_kmh, yS)
            problem = {"num_vars": D, "names": list(names), "bounds": [[0.0, 1.0]] * D}
            import warnings
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                Si = sobol_analyze.analyze(problem, Y, calc_second_order=False, num_resamples=200,
                                           conf_level=0.95, seed=seed)
            sob = {"names": list(names), "S1": [float(x) for x in Si["S1"]],
                   "S1_conf": [float(x) for x in Si["S1_conf"]],
                   "ST": [float(x) for x in Si["ST"]], "ST_conf": [float(x) for x in Si["ST_conf"]],
                   "base_samples": int(len(sob_vals) // (D + 2)), "evaluations": int(len(sob_vals)),
                   "note": "Saltelli design, Jansen/Saltelli estimators (SALib); stable samples "
                           "counted at the maximum speed"}
        el = fd = None
        linfo = {}
        if local:
            el, fd, linfo = local_elasticities(params, spec)
        g = Gains(spec.kp, spec.kd, spec.ki)
        nominal = {"cl": spec.cl, "cth": spec.cth, "kp": spec.kp, "kd": spec.kd, "ki": spec.ki,
                   "control_rate_hz": spec.control_rate_hz,
                   **{k: v_ for k, v_ in linfo.items()}}
        if "critical_speed_kmh" not in nominal:
            r0 = CriticalSpeedSolver(params, max_speed_kmh=spec.max_speed_kmh).critical_speed(
                spec.cl, spec.cth, g, spec.control_rate_hz)
            nominal.update(critical_speed_kmh=r0.critical_speed_kmh, mode=r0.mode)
        if store:
            store.finish()
        return RobustResult(spec, vals, v, np.asarray(MODES, dtype=object)[m], seed, nominal,
                            el, fd, sob, {"engine": engine.describe(), "chunks": len(tasks),
                                          "chunk_size": cs, "resumed_chunks": len(tasks) - len(todo),
                                          "worker_cpu_s": float(sum(float(d.get("cpu_s", 0.0))
                                                                    for d in done.values()))})
    finally:
        if own:
            engine.close()
