"""What the model core predicts of a scenario's run (``maglev run``'s summary): the critical
speeds of the loop that runs (per-frame gains, computation delay; a train's, with the car and
frame of the crossing) and the continuous one, and the response to the scenario's events."""
from __future__ import annotations

from maglev_core.analysis.search import CriticalSpeedSolver
from maglev_core.errors import MaglevError
from maglev_bringup.scenario import Scenario


def predict(sc: Scenario, params) -> dict:
    """Critical speeds of the scenario's loop (per-frame gains, computation delay) from the
    model core."""
    g = sc.gains
    if sc.n_cars > 1:
        return _predict_train(sc, params, g)
    from maglev_core.faults import reported_magnets_out
    from maglev_core.model.degraded import magnet_names_of
    # with magnets reported out: the degraded loop that runs once the last of them is out
    out_idx = reported_magnets_out(sc.faults, float("inf"))
    s = CriticalSpeedSolver(params, magnets_out=magnet_names_of(params, out_idx))
    sampled = s.critical_speed(sc.cl, sc.cth, g, sc.control_rate_hz, sc.delay_samples)
    cont = s.critical_speed(sc.cl, sc.cth, g, None)
    out = {}
    if out_idx:
        out["predicted_magnets_out"] = list(sampled.magnets_out)
        out["predicted_from_s"] = max(f.t_s for f in sc.faults if f.type == "magnet_out" and f.reported)
    beyond = [f for f in sc.faults if f.type == "controller_silent" or (f.type == "magnet_out" and not f.reported)]
    if beyond:
        first = min(beyond, key=lambda f: f.t_s)
        # the loop after an unreported open coil or a silent frame is not the one predicted
        out["predicted_until_s"] = first.t_s
        out["predicted_note"] = (f"the prediction holds until t = {first.t_s:g} s: the {first.type} of "
                                 f"{first.target}" + (" (not reported)" if first.type == "magnet_out" else "")
                                 + " makes a loop the core does not predict from there")
    if sc.events:
        out["predicted_transient"] = predict_transient(sc, params)
    return {**out, "predicted_critical_speed_kmh": sampled.critical_speed_kmh,
            "predicted_mode": sampled.mode,
            "predicted_criterion": sampled.criterion,
            "predicted_eigenvalue": None if sampled.eigenvalue is None else sampled.eigenvalue.to_dict(),
            "predicted_continuous_critical_speed_kmh": cont.critical_speed_kmh,
            "predicted_continuous_mode": cont.mode}


def predict_transient(sc: Scenario, params) -> dict:
    """The core's response to the scenario's events (maglev_core.analysis.event): the loop that
    runs (its plant model, control rate, delay, substeps, the initial disturbance) at the
    scenario's constant speed; for another speed profile, why there is none."""
    from maglev_core.analysis.event import event_response
    from maglev_core.model import Gains
    if sc.speed.profile != "constant":
        return {"note": "the core predicts an event at one speed: a constant speed profile only"}
    if not isinstance(sc.gains, Gains):
        return {"note": "the core's nonlinear event response takes uniform gains"}
    try:
        r = event_response(params, sc.speed.kmh, sc.cl, sc.cth, sc.gains, sc.events,
                           control_rate_hz=sc.control_rate_hz, delay_samples=sc.delay_samples,
                           plant=sc.plant_model, duration_s=sc.duration_s, substeps=sc.substeps,
                           initial={f"z_b{sc.disturbance_frame}": sc.disturbance_dz_m}
                           if sc.disturbance_dz_m else None, load_rate_hz=sc.aero_rate_hz)
    except (ValueError, MaglevError) as exc:
        return {"note": f"no prediction: {exc}"}
    keep = ("min_gap_mm", "max_gap_mm", "worst_magnet", "worst_magnet_name", "t_min_gap_s",
            "max_abs_current_change_a", "max_abs_voltage_change_v", "verdict", "limits_reached")
    return {k: v for k, v in r.summary().items() if k in keep}


def _predict_train(sc: Scenario, params, gains) -> dict:
    """The train's critical speeds (maglev_core.analysis.train): the loop that runs (every car's
    frames with the scenario's gains, its control rate and delay) and the continuous one, with
    the car and frame of the crossing."""
    from maglev_core.analysis.train import train_critical_speed
    from maglev_core.model.train import train_from
    train = train_from(params, sc.cars)
    sampled = train_critical_speed(params, train, gains, sc.control_rate_hz, sc.delay_samples)
    cont = train_critical_speed(params, train, gains, None)
    return {"predicted_critical_speed_kmh": sampled.critical_speed_kmh,
            "predicted_mode": sampled.mode, "predicted_car": sampled.car, "predicted_frame": sampled.frame,
            "predicted_frequency_hz": sampled.frequency_hz,
            "predicted_continuous_critical_speed_kmh": cont.critical_speed_kmh,
            "predicted_continuous_mode": cont.mode, "predicted_continuous_car": cont.car}
