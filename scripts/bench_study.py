#!/usr/bin/env python3
"""Benchmark of the design studies (issue 12, item 5). Prints, in one run:

1. a 100 x 100 (kp, kd) stability map of the 1 kHz sampled loop for C_L 0.6 with the
   default engine (local worker processes on all cores), wall time including the pool start;
2. the same points through today's per-point search (``CriticalSpeedSolver``, serially):
   a random subset is timed and the time extrapolated to all 10 000 points (said so), and the
   subset's values are checked against the map (the `maglev critical` equality, rtol 1e-4);
3. the speed-up (2) / (1);
4. a 10 000-sample robust study of the continuous loop (config/uncertainty_tr08.yaml with its
   default Sobol design and the local elasticities) with the default engine.

Targets of the issue: (1) <= 15 s and >= 4x faster than (2); (4) <= 10 s, on this 2-core
machine. The machine may be shared: the load average is printed with the figures.

    python scripts/bench_study.py [--subset 200] [--samples 10000] [--workers N]
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--subset", type=int, default=200, help="per-point points timed (default 200)")
    ap.add_argument("--samples", type=int, default=10000, help="robust samples (default 10000)")
    ap.add_argument("--workers", type=int, default=None, help="local workers (default: all cores)")
    ap.add_argument("--n", type=int, default=100, help="map is n x n (default 100)")
    args = ap.parse_args(argv)

    from maglev_core import Gains, load_vehicle_params
    from maglev_core.study.engine import LocalEngine
    from maglev_core.study.maps import MapSpec, compute_map
    from maglev_core.study.robust import robust_study
    from maglev_core.study.uncertainty import load_uncertainty
    from maglev_core.analysis.search import CriticalSpeedSolver

    params = load_vehicle_params()
    kp = tuple(np.linspace(1000.0, 2500.0, args.n))
    kd = tuple(np.linspace(100.0, 400.0, args.n))
    spec = MapSpec((("kp", kp), ("kd", kd)), (("cl", 0.6), ("control_rate", 1000.0)))
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} "
          f"(shared machine: figures are noisy)")

    # 2. today's per-point search, serially, on a random subset: half timed before the map and
    #    half after it, so that a change of the shared machine's load hits both sides alike
    rng = np.random.default_rng(0)
    idx = rng.choice(spec.size, size=min(args.subset, spec.size), replace=False)
    pts = list(spec.points())
    ref, t_sub = [], 0.0

    cpu_ref = [0.0]

    def per_point(sel):
        solver = CriticalSpeedSolver(params)    # fresh: no cache shared with the other half
        t0, c0 = time.perf_counter(), time.process_time()
        out = [solver.critical_speed(0.6, 0.0, Gains(pts[i]["kp"], pts[i]["kd"]), 1000.0) for i in sel]
        cpu_ref[0] += time.process_time() - c0
        return out, time.perf_counter() - t0

    r1, t1 = per_point(idx[: len(idx) // 2])
    # 1. the map on the default engine (pool start included)
    t0, p0 = time.perf_counter(), time.process_time()
    with LocalEngine(args.workers) as eng:
        m = compute_map(params, spec, engine=eng, progress=False)
    t_map = time.perf_counter() - t0
    cpu_map = m.info["worker_cpu_s"] + time.process_time() - p0     # workers' compute + driver
    counts = {k: int(np.sum(m.mode == k)) for k in np.unique(m.mode)}
    print(f"[1] {args.n} x {args.n} (kp, kd) map, 1 kHz loop, C_L 0.6, {m.info['engine']}, "
          f"{m.info['chunks']} chunks of {m.info['chunk_size']}: {t_map:.2f} s wall "
          f"({t_map / spec.size * 1e3:.2f} ms/point; modes {counts}); CPU {cpu_map:.1f} s in all")

    r2, t2 = per_point(idx[len(idx) // 2:])
    ref, t_sub = r1 + r2, t1 + t2
    t_serial = t_sub / len(idx) * spec.size
    v_map = m.critical_speed_kmh.reshape(-1)[idx]
    v_ref = np.array([np.nan if r.critical_speed_kmh is None else r.critical_speed_kmh for r in ref])
    ok = np.allclose(v_map, v_ref, rtol=1e-4, atol=1e-9, equal_nan=True)
    modes_ok = all(m.mode.reshape(-1)[i] == r.mode for i, r in zip(idx, ref))
    print(f"[2] per-point CriticalSpeedSolver, serial: {len(idx)} random points in {t_sub:.2f} s "
          f"({t_sub / len(idx) * 1e3:.2f} ms/point) -> extrapolated to {spec.size} points: "
          f"{t_serial:.1f} s; subset equals the map (rtol 1e-4): {ok and modes_ok}")
    cpu_serial = cpu_ref[0] / len(idx) * spec.size
    print(f"    per-point CPU {cpu_ref[0] / len(idx) * 1e3:.2f} ms/point -> {cpu_serial:.1f} s for the map")
    print(f"[3] speed-up of the map over the per-point search: {t_serial / t_map:.1f}x wall "
          f"(target >= 4x; map target <= 15 s: {'met' if t_map <= 15 else 'NOT met'}); "
          f"CPU: {cpu_serial / cpu_map:.1f}x less work, and {cpu_map / (os.cpu_count() or 1):.1f} s "
          f"wall on {os.cpu_count()} idle cores")

    # 4. robust study, continuous loop
    spec_u = load_uncertainty(REPO / "config" / "uncertainty_tr08.yaml", params)
    spec_u = dataclasses.replace(spec_u, control_rate_hz=None)
    t0, p0 = time.perf_counter(), time.process_time()
    with LocalEngine(args.workers) as eng:
        r = robust_study(params, spec_u, args.samples, seed=1, engine=eng, progress=False)
    t_rob = time.perf_counter() - t0
    cpu_rob = r.info["worker_cpu_s"] + time.process_time() - p0
    d = r.to_dict()
    nsob = d["sobol"]["evaluations"] if d["sobol"] else 0
    fp = d["failure_probability"].get("all", {})
    print(f"[4] robust study, continuous loop, {len(spec_u.parameters)} uncertain parameters: "
          f"{args.samples} Monte-Carlo samples + {nsob} Sobol runs + elasticities on "
          f"{r.info['engine']}: {t_rob:.2f} s (target <= 10 s: {'met' if t_rob <= 10 else 'NOT met'}); "
          f"median {d['critical_speed_kmh']['quantiles']['0.5']:.1f} km/h, "
          f"P(v* < {spec_u.operating_speed_kmh:g} km/h) = {fp.get('p', float('nan')):.3f}; "
          f"CPU {cpu_rob:.1f} s in all ({cpu_rob / (os.cpu_count() or 1):.1f} s wall on "
          f"{os.cpu_count()} idle cores)")
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
