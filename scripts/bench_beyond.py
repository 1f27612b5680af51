#!/usr/bin/env python3
"""Benchmark of the nonlinear outcome (issue 25, part 3). Prints, in one run:

1. the cost of one verdict: :func:`maglev_core.analysis.beyond.outcome` alone (one row), serially,
   at points of each kind (PD 1800/200, C_L 0.6, 1 kHz): a decay below v*, a cycle past it,
   a loss of hold after a 3 mm heave; sim time run and wall time each;
2. a 20 x 20 x 3 campaign: kp 1200..1960 (20) x speed 0.90..1.09 v* (20) x initial heave 0.1, 1
   and 3 mm, at kd 200, C_L 0.6, 1 kHz, on the default engine (local processes on all cores,
   wall time including the pool's start), its outcome counts, and the cost per verdict;
3. the same campaign's points, one row at a time (the cost without batching): a random subset
   is timed serially and the time extrapolated to all points (said so), and the subset's outcomes
   are checked against the campaign's (same outcome; amplitude within 1e-6 mm).

The machine may be shared: the load average is printed with the figures.

    python scripts/bench_beyond.py [--subset 12] [--workers N] [--max-time 120]
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--subset", type=int, default=12, help="campaign points run alone (default 12)")
    ap.add_argument("--workers", type=int, default=None, help="local workers (default: all cores)")
    ap.add_argument("--max-time", type=float, default=None, help="longest run, s of sim time (default 120)")
    args = ap.parse_args(argv)

    from maglev_core import Gains, load_vehicle_params
    from maglev_core.analysis.beyond import MAX_S, outcome
    from maglev_core.analysis.search import CriticalSpeedSolver
    from maglev_core.study.engine import LocalEngine
    from maglev_core.study.outcome_map import MAP_OUTCOMES, OutcomeMapSpec, compute_outcome_map

    max_s = args.max_time or MAX_S
    params = load_vehicle_params()
    pd = Gains(1800.0, 200.0)
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} "
          f"(shared machine: figures are noisy)")
    v_star = CriticalSpeedSolver(params).critical_speed(0.6, 0.0, pd, 1000.0).critical_speed_kmh

    print(f"1. one verdict (PD 1800/200, C_L 0.6, 1 kHz, v* = {v_star:.1f} km/h), one row, serially:")
    for what, f, d in (("a decay at 0.95 v*, 0.1 mm", 0.95, 1e-4), ("a cycle at 1.05 v*, 1 mm", 1.05, 1e-3),
                       ("loss of hold at 0.98 v*, 3 mm", 0.98, 3e-3)):
        t0 = time.perf_counter()
        o = outcome(params, f * v_star, 0.6, 0.0, pd, 1000.0, d, max_s=max_s)
        w = time.perf_counter() - t0
        print(f"   {what:32s}: {o.outcome:11s} after {o.sim_time_s:6.2f} s of sim in {w:6.2f} s "
              f"({1e6 * w / max(1, round(o.sim_time_s * 1000)):.0f} us per 1 ms step)")

    kp = tuple(np.round(np.linspace(1200.0, 1960.0, 20), 6))
    ratio = tuple(np.round(np.linspace(0.90, 1.09, 20), 6))
    spec = OutcomeMapSpec((("kp", kp), ("speed_ratio", ratio)), (0.1, 1.0, 3.0),
                          (("kd", 200.0), ("cl", 0.6)), 1000.0, 0, max_s)
    eng = LocalEngine(args.workers)
    t0 = time.perf_counter()
    m = compute_outcome_map(params, spec, engine=eng, progress=False)
    wall = time.perf_counter() - t0
    eng.close()
    counts = ", ".join(f"{k} {v}" for k, v in m.counts().items() if v)
    unsettled = int(((m.arrays["settled"] == 0) & (m.arrays["outcome"] < 4)).sum())
    print(f"2. campaign 20 x 20 x 3 = {spec.size} verdicts on {m.info['engine']}, {m.info['chunks']} chunks: "
          f"{wall:.1f} s wall, {m.info['worker_cpu_s']:.1f} s worker CPU "
          f"({1e3 * wall / spec.size:.1f} ms wall, {1e3 * m.info['worker_cpu_s'] / spec.size:.1f} ms CPU per verdict)")
    print(f"   outcomes: {counts} ({unsettled} unsettled after {max_s:g} s)")

    rng = np.random.default_rng(0)
    pts = list(spec.points())
    idx = rng.choice(len(pts), size=min(args.subset, len(pts)), replace=False)
    flat_code = m.arrays["outcome"].reshape(-1)
    flat_amp = m.arrays["amplitude"].reshape(-1)
    flat_speed = m.arrays["speed"].reshape(-1)
    t_sub, agree, ran = 0.0, 0, 0
    for i in idx:
        p = pts[i]
        if not np.isfinite(flat_speed[i]):
            continue
        t0 = time.perf_counter()
        o = outcome(params, float(flat_speed[i]), p["cl"], p["cth"], Gains(p["kp"], p["kd"], p["ki"]),
                    1000.0, 1e-3 * p["disturbance_mm"], max_s=max_s)
        t_sub += time.perf_counter() - t0
        ran += 1
        a = flat_amp[i]
        same_amp = (o.amplitude_mm is None and not np.isfinite(a)) or (
            o.amplitude_mm is not None and abs(o.amplitude_mm - a) <= 1e-6)
        agree += int(MAP_OUTCOMES[flat_code[i]] == o.outcome and same_amp)
    if ran:
        per = t_sub / ran
        est = per * spec.size
        print(f"3. one row at a time (serially, extrapolated from {ran} random points): {per:.2f} s per "
              f"verdict, about {est:.0f} s for the campaign ({est / wall:.1f} x the campaign's wall time); "
              f"{agree}/{ran} points agree with the campaign")


if __name__ == "__main__":
    main()
