#!/usr/bin/env python3
"""Benchmark of the fault work of issue 24, without ROS. Prints:

1. the monitor's fault isolation per sample (``FaultDetector.step``, the flux observer and the
   isolation rules over its 0.1 s window), microseconds per 1 kHz step, against the 1000 us a
   step lasts in real time: the share of one core it takes to keep up;
2. ``maglev critical --magnets-out`` (one degraded critical speed, sampled at 1 kHz) and the whole
   ``maglev degraded`` table (17 rows x 5 load cases), in seconds;
3. the open coil's cost in the nonlinear plant: a step of the closed loop with and without a coil
   open (the PD laws told of it).

Each figure is the median of ``--repeats`` runs (this 2-core machine is noisy).

    python scripts/bench_faults.py [--steps 5000] [--repeats 5]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from maglev_core import model
from maglev_core.analysis.degraded import single_magnet_table
from maglev_core.analysis.fault_isolation import FaultDetector
from maglev_core.analysis.search import CriticalSpeedSolver
from maglev_core.model.plant import NonlinearPlant


def _median(f, repeats):
    xs = [f() for _ in range(repeats)]
    return statistics.median(xs), min(xs), max(xs)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    p = model.load_vehicle_params()
    rng = np.random.default_rng(0)
    eq = model.equilibrium(p, model.AeroLoad(0.0, 0.0))
    I0 = eq.current.reshape(-1)
    g = p.delta0 + 1e-5 * rng.standard_normal((a.steps, 16))
    cur = I0 + 0.01 * rng.standard_normal((a.steps, 16))
    V = p.R * cur

    def fdi():
        fd = FaultDetector(p, 1e-3)
        t0 = time.perf_counter()
        for k in range(a.steps):
            fd.step(k * 1e-3, g[k], np.zeros(16), cur[k], V[k], V[k])
        return (time.perf_counter() - t0) / a.steps * 1e6

    m, lo, hi = _median(fdi, a.repeats)
    print(f"fault isolation: {m:.1f} us per sample (min {lo:.1f}, max {hi:.1f}); "
          f"{m / 10:.1f} % of one core at 1 kHz")

    G = model.Gains(1800.0, 200.0)

    def one():
        t0 = time.perf_counter()
        CriticalSpeedSolver(p, magnets_out=("f1m1",)).critical_speed(0.6, 0.0, G, 1000.0)
        return time.perf_counter() - t0

    def table():
        t0 = time.perf_counter()
        single_magnet_table(p, G, 1000.0)
        return time.perf_counter() - t0

    m, lo, hi = _median(one, a.repeats)
    print(f"maglev critical --magnets-out f1m1 (1 kHz): {m * 1e3:.1f} ms (min {lo * 1e3:.1f}, max {hi * 1e3:.1f})")
    m, lo, hi = _median(table, max(1, a.repeats // 2))
    print(f"maglev degraded table (17 x 5, 1 kHz): {m:.2f} s (min {lo:.2f}, max {hi:.2f})")

    def plant(open_coil):
        # the closed loop (PD laws told of the open coil): the plant's step alone is timed
        from maglev_core.laws import PDLaw
        out = (0,) if open_coil else ()
        load = model.aero_load(p, 300 / 3.6, 0.6, 0.0)
        pl = NonlinearPlant(p)
        pl.reset(load, {"z_b1": 1e-4}, magnets_out=out)
        laws = [PDLaw(p, j, G) for j in range(1, 5)]
        for law in laws:
            law.set_magnets_out(out)
            law.set_load(load)
        spent = 0.0
        for _ in range(a.steps):
            gp, gr = pl.gaps(), pl.gap_rates()
            v = np.concatenate([laws[j].voltages(gp[4 * j:4 * j + 4], gr[4 * j:4 * j + 4], 1e-3) for j in range(4)])
            t0 = time.perf_counter()
            pl.step(v, 1e-3)
            spent += time.perf_counter() - t0
        return spent / a.steps * 1e6

    m0, _, _ = _median(lambda: plant(False), a.repeats)
    m1, _, _ = _median(lambda: plant(True), a.repeats)
    print(f"nonlinear plant step: {m0:.1f} us healthy, {m1:.1f} us with a coil open (x{m1 / m0:.2f})")


if __name__ == "__main__":
    main()
