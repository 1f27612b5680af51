#!/usr/bin/env python3
"""Benchmark of the nonlinear train's time step (:class:`maglev_core.model.train_plant.TrainPlant`).

Measures the wall time of one ``TrainPlant.step(V, 1e-3)`` (RK4 of N cars of the 36-state
nonlinear vehicle with their couplers, the plant node's hot path in a train run at 1 kHz) for
N = 1, 2, 3 of the paper's cars [(0.6, 1.0), (0.1, 0.035), (0.35, 0.78)] at 400 km/h, beside
``NonlinearPlant.step`` of one car (the first car's load) for reference. Every plant starts at
``reset(400 / 3.6, {"z_b1": 1e-4})`` (the lone car: ``reset(load, {"z_b1": 1e-4})``).

Cases (only the ``step`` calls are timed; µs per step):

``held``
    the voltages held at V = R I of the start (the coils' ohmic voltages), steps counted in
    blocks of 200 from a fresh reset: the open loop is unstable, so the blocks stop before a
    magnet nears the stop (free flight, one RK4 step per ``step``).
``pd``
    ``--steps`` steps under the PD law V = R I0 + 1800 (delta - delta0) + 200 d(delta)/dt of
    every magnet (I0 the start's currents; the sign of maglev_controller.laws.PDLaw), the
    voltages computed from ``gaps()`` / ``gap_rates()`` before each step: what a ROS run does.
``contact``
    200 steps with the voltages held after the open loop brought a magnet into the contact
    zone (``CONTACT_SUBSTEPS`` RK4 substeps per ``step``).

Each case is repeated ``--repeats`` times; the best and the median of the repeats' means are
printed (``--json``: as one JSON object). The working tree's ``src/maglev_core`` is imported
ahead of an installed one, so edits are measured without ``make build``.

Usage: ``python scripts/bench_train_plant.py [--steps 2000] [--repeats 3] [--json]`` (after
``source ros2_ws/activate.sh``, or via ``make bench``).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "maglev_core"))

import numpy as np  # noqa: E402

from maglev_core import model  # noqa: E402
from maglev_core.model.params import load_vehicle_params  # noqa: E402
from maglev_core.model.plant import CONTACT_ZONE, NonlinearPlant  # noqa: E402
from maglev_core.model.train import train_from  # noqa: E402
from maglev_core.model.train_plant import TrainPlant  # noqa: E402

CARS = [(0.6, 1.0), (0.1, 0.035), (0.35, 0.78)]
SPEED_MPS = 400.0 / 3.6
DISPLACEMENT = {"z_b1": 1e-4}
DT = 1e-3
KP, KD = 1800.0, 200.0
BLOCK = 200


def _factory(p, n_cars):
    """A function that returns a plant at the start (None: the lone NonlinearPlant)."""
    if n_cars is None:
        load = model.aero_load(p, SPEED_MPS, *CARS[0])

        def make():
            pl = NonlinearPlant(p)
            pl.reset(load, dict(DISPLACEMENT))
            return pl
    else:
        train = train_from(p, CARS[:n_cars])

        def make():
            pl = TrainPlant(p, train)
            pl.reset(SPEED_MPS, dict(DISPLACEMENT))
            return pl
    return make


def _held(p, make, steps):
    total, done = 0.0, 0
    while done < steps:
        pl = make()
        V = p.R * pl.currents()
        k = min(BLOCK, steps - done)
        t = time.perf_counter()
        for _ in range(k):
            pl.step(V, DT)
        total += time.perf_counter() - t
        done += k
    return total / steps


def _pd(p, make, steps):
    pl = make()
    ff = p.R * pl.currents()
    total = 0.0
    for _ in range(steps):
        V = ff + KP * (pl.gaps() - p.delta0) + KD * pl.gap_rates()
        t = time.perf_counter()
        pl.step(V, DT)
        total += time.perf_counter() - t
    if not pl.is_finite():
        raise RuntimeError("the PD loop diverged")
    return total / steps


def _contact(p, make, steps=BLOCK):
    pl = make()
    V = p.R * pl.currents()
    for _ in range(5000):
        if pl.min_gap() < CONTACT_ZONE:
            break
        pl.step(V, DT)
    else:
        raise RuntimeError("the open loop did not reach the contact zone")
    t = time.perf_counter()
    for _ in range(steps):
        pl.step(V, DT)
    return (time.perf_counter() - t) / steps


CASES = {"held": _held, "pd": _pd, "contact": lambda p, make, steps: _contact(p, make)}


def measure(steps=2000, repeats=3):
    """{plant: {case: {"best_us", "median_us"}}}, plants "NonlinearPlant", "TrainPlant N=1".."N=3"."""
    p = load_vehicle_params()
    out = {}
    for name, n in [("NonlinearPlant", None)] + [(f"TrainPlant N={n}", n) for n in (1, 2, 3)]:
        make = _factory(p, n)
        _held(p, make, 50)                                   # warm up
        res = {}
        for case, fn in CASES.items():
            us = [fn(p, make, steps) * 1e6 for _ in range(repeats)]
            res[case] = {"best_us": min(us), "median_us": statistics.median(us)}
        out[name] = res
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=2000, help="steps timed per case and repeat (default 2000)")
    ap.add_argument("--repeats", type=int, default=3, help="repeats of each case (default 3)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    a = ap.parse_args(argv)
    res = measure(a.steps, a.repeats)
    if a.json:
        print(json.dumps({"steps": a.steps, "repeats": a.repeats, "dt_s": DT, "numpy": np.__version__,
                          "results": res}, indent=1))
        return
    print(f"plant step, µs per 1 ms step (best / median of {a.repeats} repeats of {a.steps} steps; "
          f"contact: {BLOCK} steps)")
    print(f"{'plant':<16}" + "".join(f"{c:>20}" for c in CASES))
    for name, res in res.items():
        print(f"{name:<16}" + "".join(f"{r['best_us']:>11.1f} / {r['median_us']:<6.1f}" for r in res.values()))


if __name__ == "__main__":
    main()
