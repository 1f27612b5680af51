"""``maglev event``: the loop's response to an unsteady aerodynamic event (a passing train, a
gust, a tunnel entry), and whether the gap survives it.

Examples::

    maglev event --speed 400 --cl 0.6 --event passing_train --json
    maglev event --speed 400 --cl 0.6 --event one_minus_cos:0.2:0.3:0.1 --control-rate 1000 \\
        --plant nonlinear --plot event.png
    maglev event --speed 400 --cl 0.6 --event gust --survive --json
    maglev event --speeds 200:450:50 --cl 0.6 --event passing_train --survive --out survive.csv

Conventions (docs/events.md): an event adds dC_L(t), dC_theta(t) to the steady coefficients;
the controllers' feedforward follows the steady load only, unless ``--known``.
"""
from __future__ import annotations

from maglev_core import jsonio
from maglev_bringup.cli_common import (CliError, add_common, add_load_and_gains, add_outputs, check_delay,
                                       gains_from_args, number_range, positive, save_plot,
                                       vehicle_params, write_rows)


def register(sub):
    p = sub.add_parser("event", help="response to an unsteady aerodynamic event: smallest gap, "
                                     "current and voltage, verdict; --survive: the largest event")
    sp = p.add_mutually_exclusive_group(required=True)
    sp.add_argument("--speed", type=positive("--speed"), default=None, metavar="KMH")
    sp.add_argument("--speeds", type=number_range("--speeds"), default=None, metavar="START:STOP:STEP",
                    help="with --survive: the survivable event over speed (a map)")
    p.add_argument("--event", action="append", required=True, metavar="SHAPE:DCL:DCTH:TAU[:T0]|PRESET[:T0]",
                   help="one_minus_cos or step_ramp with its dC_L, dC_theta amplitudes and duration "
                        "(s), or a preset (passing_train, gust, tunnel_entry); repeatable, the events add")
    add_load_and_gains(p)
    add_common(p)
    p.add_argument("--known", action="store_true",
                   help="the controllers know the events and feed them forward too (default: a "
                        "disturbance the loop must reject)")
    p.add_argument("--plant", choices=("linear", "nonlinear"), default="linear",
                   help="linear: Eq. (15), exact; nonlinear: the core's plant with the frame laws "
                        "(needs --control-rate) and the vehicle file's voltage and current limits")
    p.add_argument("--duration", type=positive("--duration"), default=None, metavar="S",
                   help="default: the last event's end + 1 s")
    p.add_argument("--dt", type=positive("--dt"), default=1e-3, metavar="S",
                   help="output step of the continuous linear loop (sampled: the control period)")
    p.add_argument("--survive", action="store_true",
                   help="search the largest factor on the events' amplitudes that keeps the gap at "
                        "or above the vehicle file's limits.min_allowed_gap")
    p.add_argument("--max-factor", type=positive("--max-factor"), default=100.0, metavar="K",
                   help="top of the --survive search")
    add_outputs(p, "write the time series (or the --survive rows), .csv or .json",
                "save a plot (gaps, currents, voltages; or the map)")
    p.set_defaults(func=cmd_event)


def _events(args):
    from maglev_core.model.events import parse_event
    return [parse_event(e, known=args.known) for e in args.event]


def cmd_event(args):
    from maglev_core.analysis.event import event_response, survivable_factor
    from maglev_core.model import Gains
    params = vehicle_params(args)
    check_delay(args)
    events = _events(args)
    gains = gains_from_args(args)
    if args.plant == "nonlinear" and not isinstance(gains, Gains):
        raise CliError("maglev event: --frame-gains: the nonlinear plant takes uniform --kp/--kd/--ki")
    opts = dict(control_rate_hz=args.control_rate, delay_samples=args.delay_samples, plant=args.plant,
                duration_s=args.duration, dt=args.dt)
    if args.speeds is not None and not args.survive:
        raise CliError("maglev event: --speeds: a map over speed is of --survive (give --speed for "
                       "one response)")
    if args.survive:
        speeds = [args.speed] if args.speed is not None else list(args.speeds)
        rows = [survivable_factor(params, v, args.cl, args.cth, gains, events,
                                  max_factor=args.max_factor, **opts).to_dict() for v in speeds]
        for r in rows:
            r["min_allowed_gap_mm"] = 1e3 * params.min_allowed_gap
            r["events"] = [e.to_dict() for e in events]
        if args.out:
            write_rows(args.out, [{k: v for k, v in r.items() if k != "events"} for r in rows])
        if args.plot:
            save_plot(_plot_survival(rows), args.plot)
        if args.json:
            print(jsonio.dumps(rows[0] if args.speed is not None else rows, indent=1))
        elif not args.out:
            for r in rows:
                f = r["survivable_factor"]
                print(f"{r['speed_kmh']:g} km/h: " + ("no event survivable (the steady loop fails or "
                      "the smallest event already reaches the limit)" if f is None else
                      f"the events survive up to x{f:.4g} their amplitude (min gap "
                      f"{r['min_gap_mm_at_factor']:.3f} mm" + (", the search's top)" if f >= args.max_factor
                                                                else ")")))
        return 0
    res = event_response(params, args.speed, args.cl, args.cth, gains, events, **opts)
    s = res.summary()
    if args.out:
        write_rows(args.out, _rows(res))
    if args.plot:
        save_plot(res.plot(), args.plot)
    if args.json:
        print(jsonio.dumps(s, indent=1))
    else:
        print(f"{s['verdict']}: smallest gap {s['min_gap_mm']:.3f} mm at magnet {s['worst_magnet']} "
              f"({s['worst_magnet_name']}), t = {s['t_min_gap_s']:.3f} s (allowed {s['min_allowed_gap_mm']:g} mm)")
        print(f"  largest gap {s['max_gap_mm']:.3f} mm; current change up to "
              f"{s['max_abs_current_change_a']:.3f} A, voltage change up to {s['max_abs_voltage_change_v']:.3f} V")
        for h in s["limits_reached"]:
            print(f"  {h['limit']} limit reached first at t = {h['first_t_s']:.3f} s on magnet "
                  f"{h['first_magnet']} ({h['steps_at_limit']} steps at the limit)")
        if not s["steady_loop_stable"]:
            print("  the steady loop is unstable at this speed: the response grows whatever the event")
    return 0


def _rows(res):
    return [{"t_s": float(t), **{f"gap_{n}_m": float(g) for n, g in zip(res.names, gr)},
             **{f"current_{n}_a": float(c) for n, c in zip(res.names, cr)},
             **{f"voltage_{n}_v": float(v) for n, v in zip(res.names, vr)}}
            for t, gr, cr, vr in zip(res.t, res.gap, res.current, res.voltage)]


def _plot_survival(rows):
    from maglev_core.plot.figures import _axes
    ax = _axes(None)
    v = [r["speed_kmh"] for r in rows]
    f = [r["survivable_factor"] if r["survivable_factor"] is not None else float("nan") for r in rows]
    ax.plot(v, f, "o-")
    ax.axhline(1.0, color="k", lw=1, ls="--", label="the event as given")
    ax.set_xlabel("speed (km/h)")
    ax.set_ylabel("survivable factor on the event's amplitude")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return ax
