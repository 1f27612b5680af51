"""Logs made without ROS: a linear closed-loop run written as the recorder would.

For tests and benchmarks (no data files are shipped): the sampled loop of
Eq. (15) after the paper's z_b1 = 0.1 mm disturbance, at one constant speed
(:func:`maglev_core.analysis.response.linear_response`) or on a speed ramp (the
loop relinearised every 0.1 s at the current speed), on every topic of the
contract at the control rate, with aero load and speed at 100 Hz, gain
declarations, and the monitor's diagnostics and eigenvalues as the model
gives them. Gaps are delta_0 + s, currents I_0 + i. The voltages are the
ohmic part R (I_0 + i) only (the controller's output is not modelled here).
Log times run at real time from ``start_wall_ns``.

With ``guideway`` (a :mod:`maglev_core.ride.guideway` profile) the loop starts at
rest and is driven by the guideway instead
(:func:`maglev_core.ride.time_response.time_response`, sampled at the control rate): the log
then also carries ``/maglev/guideway`` (r_n, dr_n/dt) and ``/maglev/car_body``
(heave and pitch with their accelerations), as the plant publishes them, and
the gaps are delta_0 + s - r.
"""
from __future__ import annotations

import json

import numpy as np

from maglev_interfaces import cdr
from maglev_interfaces import contract, identity
from maglev_log import mcap_log
from maglev_core import model
from maglev_core.model import Gains
from maglev_core.model.params import load_vehicle_params
from maglev_core.analysis.response import linear_response
from maglev_core.analysis.eigen import operating_point
from maglev_core.analysis.search import CriticalSpeedSolver


#: the run identity of a synthetic log (maglev_interfaces.identity)
SYNTHETIC_RUN = "synthetic"

def _simulate(params, speed_kmh, ramp_kmh_per_s, cl, cth, gains, control_rate_hz, duration_s,
              relin_s=0.1):
    """(t, gap fluctuation, currents I0 + i, speed km/h per step, eigen track [(t, lam)])."""
    from maglev_core.analysis.response import closed_loop_transition, initial_state
    if not ramp_kmh_per_s:
        res = linear_response(params, speed_kmh, cl, cth, gains, duration_s, dt=1.0 / control_rate_hz,
                              control_rate_hz=control_rate_hz)
        eq = model.equilibrium(params, model.aero_load(params, speed_kmh * model.KMH, cl, cth))
        lam = np.asarray(operating_point(params, speed_kmh, cl, cth, gains, control_rate_hz).eigenvalues)
        return (res.t, res.gap, eq.current.ravel()[None, :] + res.current,
                np.full(len(res.t), float(speed_kmh)), [(0.0, lam)])
    T = 1.0 / control_rate_hz
    steps = int(round(duration_s / T))
    per = max(1, int(round(relin_s / T)))
    Cs = None
    gap = np.empty((steps + 1, 16))
    cur = np.empty((steps + 1, 16))
    kmh = speed_kmh + ramp_kmh_per_s * np.arange(steps + 1) * T
    track = []
    x = None
    for k in range(steps + 1):
        if k % per == 0:
            F, eq, _ = closed_loop_transition(params, kmh[k], cl, cth, gains, control_rate_hz)
            if x is None:
                x = initial_state(params, F.shape[0], z_b1=1e-4)
                Cs, _ = model.gap_output_matrix(params, F.shape[0])
            i0 = eq.current.ravel()
            track.append((k * T, np.asarray(operating_point(params, kmh[k], cl, cth, gains,
                                                            control_rate_hz).eigenvalues)))
        gap[k] = Cs @ x
        cur[k] = i0 + x[20:36]
        x = F @ x
    return np.arange(steps + 1) * T, gap, cur, kmh, track


def write_synthetic_log(output, duration_s: float = 10.0, speed_kmh: float = 482.3, cl: float = 0.6,
                        cth: float = 0.0, gains: Gains = Gains(1800.0, 200.0),
                        control_rate_hz: float = 1000.0, compression: str = "zstd",
                        start_wall_ns: int = 1_700_000_000_000_000_000, with_monitor: bool = True,
                        params=None, ramp_kmh_per_s: float = 0.0, guideway=None,
                        guideway_start_m: float = 0.0, **writer_options) -> dict:
    """Write the log; returns {"path", "counts", "prediction"}. With ``ramp_kmh_per_s`` the
    speed rises from ``speed_kmh`` at that rate; with ``guideway`` (a profile, constant speed
    only) the run is the loop's response to it (module docstring)."""
    params = params or load_vehicle_params(None)
    T = 1.0 / control_rate_hz
    body = None
    if guideway is not None:
        if ramp_kmh_per_s:
            raise ValueError("a synthetic guideway run is at constant speed (ramp_kmh_per_s = 0)")
        from maglev_core.ride.time_response import time_response
        m = 4
        tr = time_response(params, speed_kmh, cl, cth, gains, guideway, duration_s,
                           control_rate_hz=control_rate_hz, substeps=m, start_m=guideway_start_m)
        k = slice(0, None, m)
        eq = model.equilibrium(params, model.aero_load(params, speed_kmh * model.KMH, cl, cth))
        t_s, gap = tr.t[k], tr.gap[k]
        cur = eq.current.ravel()[None, :] + tr.current[k]
        kmh = np.full(len(t_s), float(speed_kmh))
        lam = np.asarray(operating_point(params, speed_kmh, cl, cth, gains, control_rate_hz).eigenvalues)
        track = [(0.0, lam)]
        body = (tr.x[k][:, [0, 2]], tr.x[k][:, [1, 3]], tr.body_accel[k], tr.r[k], tr.r_rate[k])
        rates = tr.x[k][:, 1:20:2] @ model.structure(params).H.T - tr.r_rate[k]
    else:
        t_s, gap, cur, kmh, track = _simulate(params, speed_kmh, ramp_kmh_per_s, cl, cth, gains,
                                              control_rate_hz, duration_s)
    names = contract.magnet_names()
    gaps = params.delta0 + gap
    if body is None:
        rates = np.gradient(gap, T, axis=0)
    volts = params.R * cur
    w = mcap_log.BagWriter(output, compression=compression, **writer_options)

    def topic(name):
        rel, dur, depth = contract.offered_qos(name)
        return w.add_topic(name, contract.all_topics()[name], [mcap_log.qos_profile(rel, dur, depth)])

    t_clock, t_gaps, t_cur = topic(contract.CLOCK), topic(contract.GAPS), topic(contract.CURRENTS)
    t_volt = {j: topic(contract.voltage_topic(j)) for j in range(1, 5)}
    t_aero, t_speed = topic(contract.AERO), topic(contract.SPEED)
    t_diag = topic(contract.DIAGNOSTICS)
    if body is not None:
        t_gw, t_body = topic(contract.GUIDEWAY), topic(contract.CAR_BODY)
        body_names = list(contract.CAR_BODY_NAMES)
    # what the plant and the controllers declare (latched) at start-up
    run = SYNTHETIC_RUN        # the run identity every message carries (maglev_interfaces.identity)
    loop = {"control_rate_hz": control_rate_hz, "delay_samples": 0, "vehicle_file": "",
            "model": "linear", "node": "/maglev_plant", "run": run}
    w.write(topic(contract.LOOP), start_wall_ns, cdr.encode_string(json.dumps(loop, sort_keys=True)))
    decl = {"law": "pid" if gains.has_integral else "pd", "kp": gains.kp, "kd": gains.kd, "ki": gains.ki,
            "run": run}
    for j in range(1, 5):
        w.write(topic(contract.gains_topic(j)), start_wall_ns, cdr.encode_string(json.dumps({"frame": j, **decl})))
    pred = CriticalSpeedSolver(params).critical_speed(cl, cth, gains, control_rate_hz)
    v_crit = pred.critical_speed_kmh
    t_eig = topic(contract.MONITOR_EIGENVALUES) if with_monitor else None
    track_i = 0
    first = None
    fm = contract.frame_magnet_names
    aero_every = max(1, int(round(control_rate_hz / 100.0)))
    diag_every = max(1, int(round(control_rate_hz / 5.0)))
    for k in range(len(t_s)):
        ns = int(round(t_s[k] * 1e9))
        wall = start_wall_ns + ns
        w.write(t_gaps, wall, cdr.encode_joint_state(ns, names, gaps[k], rates[k], frame_id=run))
        w.write(t_clock, wall + 2000, cdr.encode_clock(ns))
        w.write(t_cur, wall + 4000, cdr.encode_joint_state(ns, names, effort=cur[k], frame_id=run))
        if body is not None:
            w.write(t_gw, wall + 4500, cdr.encode_joint_state(ns, names, body[3][k], body[4][k], frame_id=run))
            w.write(t_body, wall + 4700, cdr.encode_joint_state(ns, body_names, body[0][k], body[1][k],
                                                                 body[2][k], frame_id=run))
        for j in range(1, 5):
            w.write(t_volt[j], wall + 100_000 + 1000 * j,
                    cdr.encode_joint_state(ns, fm(j), effort=volts[k, 4 * (j - 1):4 * j], frame_id=run))
        if k % aero_every == 0:
            load = model.aero_load(params, kmh[k] * model.KMH, cl, cth)
            w.write(t_speed, wall + 5900, cdr.encode_twist_stamped(ns, (kmh[k] * model.KMH, 0.0, 0.0),
                                                                    frame_id=run))
            w.write(t_aero, wall + 6000, cdr.encode_wrench_stamped(ns, (0.0, 0.0, load.lift),
                                                                    (0.0, load.moment, 0.0), frame_id=run))
        if not with_monitor:
            continue
        if track_i < len(track) and t_s[k] >= track[track_i][0] - 1e-12:
            lam = track[track_i][1]
            track_i += 1
            w.write(t_eig, wall + 7500, cdr.encode_float64_multiarray(
                np.column_stack([lam.real, lam.imag]).ravel(),
                [(identity.eigenvalue_label(run), len(lam), 2 * len(lam)), ("re,im", 2, 2)]))
        unstable = v_crit is not None and kmh[k] >= v_crit
        if unstable and first is None:
            first = (kmh[k], t_s[k])
        if k % diag_every == 0:
            vals = {"failure_mode": pred.mode if unstable else "none",
                    "predicted_critical_speed_kmh": v_crit, "predicted_mode": pred.mode,
                    "margin_kmh": None if v_crit is None else v_crit - kmh[k], "speed_kmh": kmh[k],
                    "first_failure_mode": pred.mode if first else None,
                    "first_failure_speed_kmh": first[0] if first else None,
                    "first_failure_time_s": first[1] if first else None,
                    "first_failure_source": "model" if first else None}
            st = {"level": 2 if unstable else 0, "name": "maglev stability monitor",
                  "message": "synthetic", "hardware_id": "maglev_monitor",
                  "values": {kk: ("None" if vv is None else vv) for kk, vv in vals.items()}}
            w.write(t_diag, wall + 8000, cdr.encode_diagnostic_array(ns, [st], frame_id=run))
    w.close()
    return {"path": str(w.file_paths[0]), "paths": [str(f) for f in w.file_paths], "counts": w.counts(),
            "prediction": pred}
