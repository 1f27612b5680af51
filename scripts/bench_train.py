#!/usr/bin/env python3
"""Benchmark: the critical-speed search of a train of cars (issue 21, part 4) beside one car's.

Prints the median wall time of a full search (no cache carried between repeats) for the lone
front car and for the paper's three-car train (config/train_tr08_3car.yaml), continuous and
sampled at 1 kHz, PD 1800/200. Target (issue 21): the train's continuous search <= 50 ms.
``--one-blas-thread``: BLAS limited as in the study workers and the nodes (maglev_core.blas);
the sampled search's expm then takes one thread instead of spinning two (its last digits change).

    python scripts/bench_train.py [--repeats 5] [--json] [--one-blas-thread]
"""
import argparse
import json
import statistics
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--one-blas-thread", action="store_true")
    a = ap.parse_args()
    if a.one_blas_thread:
        from maglev_core.blas import one_blas_thread
        one_blas_thread(environ=True)        # environ: also scipy's BLAS, loaded later
    from maglev_core.analysis.search import CriticalSpeedSolver
    from maglev_core.analysis.train import train_critical_speed
    from maglev_core.model import Gains
    from maglev_core.model.params import load_vehicle_params
    from maglev_core.model.train import train_from
    p = load_vehicle_params()
    g = Gains(1800.0, 200.0)
    cars = [(0.6, 1.0), (0.1, 0.035), (0.35, 0.78)]
    rows = []
    for rate in (None, 1000.0):
        for label, fn in (
                ("one car (front, C_L 0.6, C_theta 1.0)",
                 lambda: CriticalSpeedSolver(p).critical_speed(0.6, 1.0, g, rate)),
                ("three-car train", lambda: train_critical_speed(p, train_from(p, cars), g, rate))):
            ts, r = [], None
            for _ in range(a.repeats):
                t0 = time.perf_counter()
                r = fn()
                ts.append(time.perf_counter() - t0)
            rows.append({"case": label, "control_rate_hz": rate, "median_ms": 1e3 * statistics.median(ts),
                         "critical_speed_kmh": r.critical_speed_kmh, "mode": r.mode,
                         "car": getattr(r, "car", 1)})
    if a.json:
        print(json.dumps(rows, indent=1))
        return 0
    for x in rows:
        rate = "continuous" if x["control_rate_hz"] is None else f"{x['control_rate_hz']:g} Hz"
        print(f"{x['case']:<40} {rate:>10}: {x['median_ms']:8.1f} ms median  -> "
              f"{x['critical_speed_kmh']:.1f} km/h, {x['mode']} (car {x['car']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
