"""Logs made without ROS: a linear closed-loop run written as the recorder would.

For tests and benchmarks (no data files are shipped): the sampled loop of
Eq. (15) at one constant speed, after the paper's z_b1 = 0.1 mm disturbance
(:func:`maglev_sim.core.response.linear_response`), on every topic of the
contract at the control rate, with aero load and speed at 100 Hz, gain
declarations, and the monitor's diagnostics and eigenvalues as the model
gives them. Gaps are delta_0 + s, currents I_0 + i. The voltages are the
ohmic part R (I_0 + i) only (the controller's output is not modelled here).
Log times run at real time from ``start_wall_ns``.
"""
from __future__ import annotations

import json

import numpy as np

from . import cdr, contract, mcap_log
from .core import model
from .core.model import Gains
from .core.params import load_vehicle_params
from .core.response import linear_response
from .core.stability import CriticalSpeedSolver, operating_point

_QOS = {"sensor": ("best_effort", "volatile", 100), "state": ("reliable", "transient_local", 100),
        "latched": ("reliable", "transient_local", 1), "reliable": ("reliable", "volatile", 100)}


def write_synthetic_log(output, duration_s: float = 10.0, speed_kmh: float = 482.3, cl: float = 0.6,
                        cth: float = 0.0, gains: Gains = Gains(1800.0, 200.0),
                        control_rate_hz: float = 1000.0, compression: str = "zstd",
                        start_wall_ns: int = 1_700_000_000_000_000_000, with_monitor: bool = True,
                        params=None) -> dict:
    """Write the log; returns {"path", "counts", "prediction"}."""
    params = params or load_vehicle_params(None)
    T = 1.0 / control_rate_hz
    res = linear_response(params, speed_kmh, cl, cth, gains, duration_s, dt=T,
                          control_rate_hz=control_rate_hz)
    eq = model.equilibrium(params, model.aero_load(params, speed_kmh * model.KMH, cl, cth))
    names = contract.magnet_names()
    gaps = params.delta0 + res.gap
    rates = np.gradient(res.gap, T, axis=0)
    cur = eq.current.ravel()[None, :] + res.current
    volts = params.R * cur
    load = eq.load
    w = mcap_log.BagWriter(output, compression=compression)

    def topic(name):
        rel, dur, depth = _QOS[contract.qos_class(name) or "reliable"]
        return w.add_topic(name, contract.all_topics()[name], [mcap_log.qos_profile(rel, dur, depth)])

    t_clock, t_gaps, t_cur = topic(contract.CLOCK), topic(contract.GAPS), topic(contract.CURRENTS)
    t_volt = {j: topic(contract.voltage_topic(j)) for j in range(1, 5)}
    t_aero, t_speed = topic(contract.AERO), topic(contract.SPEED)
    t_diag = topic(contract.DIAGNOSTICS)
    decl = {"law": "pid" if gains.has_integral else "pd", "kp": gains.kp, "kd": gains.kd, "ki": gains.ki,
            "control_rate_hz": control_rate_hz}
    for j in range(1, 5):
        w.write(topic(contract.gains_topic(j)), start_wall_ns, cdr.encode_string(json.dumps({"frame": j, **decl})))
    pred = CriticalSpeedSolver(params).critical_speed(cl, cth, gains, control_rate_hz)
    mon = {}
    if with_monitor:
        t_eig = topic(contract.MONITOR_EIGENVALUES)
        ea = operating_point(params, speed_kmh, cl, cth, gains, control_rate_hz)
        lam = np.asarray(ea.eigenvalues)
        eig_bytes = cdr.encode_float64_multiarray(np.column_stack([lam.real, lam.imag]).ravel(),
                                                  [("eigenvalue", len(lam), 2 * len(lam)), ("re,im", 2, 2)])
        w.write(t_eig, start_wall_ns, eig_bytes)
        unstable = pred.critical_speed_kmh is not None and speed_kmh >= pred.critical_speed_kmh
        mon = {"failure_mode": pred.mode if unstable else "none",
               "largest_real_part_per_s": float(np.max(lam.real)),
               "predicted_critical_speed_kmh": pred.critical_speed_kmh, "predicted_mode": pred.mode,
               "margin_kmh": None if pred.critical_speed_kmh is None else pred.critical_speed_kmh - speed_kmh,
               "speed_kmh": speed_kmh,
               "first_failure_mode": pred.mode if unstable else None,
               "first_failure_speed_kmh": speed_kmh if unstable else None,
               "first_failure_time_s": 0.0 if unstable else None,
               "first_failure_source": "model" if unstable else None}
    fm = contract.frame_magnet_names
    aero_every = max(1, int(round(control_rate_hz / 100.0)))
    diag_every = max(1, int(round(control_rate_hz / 5.0)))
    for k in range(len(res.t)):
        ns = int(round(res.t[k] * 1e9))
        wall = start_wall_ns + ns
        w.write(t_gaps, wall, cdr.encode_joint_state(ns, names, gaps[k], rates[k]))
        w.write(t_clock, wall + 2000, cdr.encode_clock(ns))
        w.write(t_cur, wall + 4000, cdr.encode_joint_state(ns, names, effort=cur[k]))
        for j in range(1, 5):
            w.write(t_volt[j], wall + 100_000 + 1000 * j,
                    cdr.encode_joint_state(ns, fm(j), effort=volts[k, 4 * (j - 1):4 * j]))
        if k % aero_every == 0:
            w.write(t_aero, wall + 6000, cdr.encode_wrench_stamped(ns, (0.0, 0.0, load.lift),
                                                                    (0.0, load.moment, 0.0)))
            w.write(t_speed, wall + 7000, cdr.encode_float64(speed_kmh * model.KMH))
        if with_monitor and k % diag_every == 0:
            st = {"level": 2 if mon["failure_mode"] != "none" else 0, "name": "maglev stability monitor",
                  "message": "synthetic", "hardware_id": "maglev_monitor",
                  "values": {kk: ("None" if vv is None else vv) for kk, vv in mon.items()}}
            w.write(t_diag, wall + 8000, cdr.encode_diagnostic_array(ns, [st]))
    w.close()
    return {"path": str(w.path), "counts": w.counts(), "prediction": pred}
