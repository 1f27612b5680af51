#!/usr/bin/env python3
"""Benchmark of ``maglev ride`` (issue 13, item 7): the ride table for 20 speeds with a
2000-line spectrum, continuous and sampled (1 kHz), target <= 2 s.

Prints wall-clock and process (CPU) time of the table (critical speed included), best of
``--repeat`` runs, and the per-speed cost. Run: python scripts/bench_ride.py
"""
from __future__ import annotations

import argparse
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--lines", type=int, default=2000)
    args = ap.parse_args()
    from maglev_core.ride import guideway as gw
    from maglev_core.ride import quality as ride
    from maglev_core.model import Gains
    from maglev_core.model.params import load_vehicle_params
    params = load_vehicle_params(None)
    speeds = [100.0 + 21.0 * i for i in range(20)]          # 100 .. 499 km/h
    spectrum = gw.spectrum_by_name("german_high")
    for label, rate in (("continuous", None), ("sampled 1 kHz", 1000.0)):
        best_wall, best_cpu = float("inf"), float("inf")
        for _ in range(args.repeat):
            w0, c0 = time.perf_counter(), time.process_time()
            table = ride.ride_table(params, speeds, 0.6, 0.0, Gains(1800.0, 200.0), spectrum, (1.0, 200.0),
                                    args.lines, 1.0, rate)
            best_wall = min(best_wall, time.perf_counter() - w0)
            best_cpu = min(best_cpu, time.process_time() - c0)
        ok = sum(r.stable for r in table.rows)
        print(f"ride table, {label}: 20 speeds x {args.lines} lines: {best_wall:.3f} s wall, "
              f"{best_cpu:.3f} s CPU (best of {args.repeat}; {best_wall / 20 * 1e3:.1f} ms per speed; "
              f"{ok} stable rows; critical speed {table.critical_speed_kmh:.1f} km/h) "
              f"-> {'PASS' if best_wall <= 2.0 else 'FAIL'} (target 2 s)")


if __name__ == "__main__":
    main()
