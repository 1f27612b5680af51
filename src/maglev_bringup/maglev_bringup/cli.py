"""``maglev``: the command line of the maglev stability tool.

Subcommands (``maglev <cmd> --help`` for each):

critical   critical speed and failure mode of one configuration (--magnets-out: degraded)
degraded   critical speed with each single magnet out, for the default load cases
tables     the paper's Tables 1 and 2
sweep      critical speed versus one gain or the control rate
locus      closed-loop eigenvalues versus speed (root locus, Fig. 2)
response   linear time history of the gaps after the paper's disturbance
event      response to an unsteady aerodynamic event (smallest gap, verdict, --survive)
beyond     the nonlinear outcome near and past the critical speed, and the bifurcation
run        run a scenario: plant, aero and controller nodes over ROS 2
"""
from __future__ import annotations

import importlib
import sys

from maglev_core import jsonio
from maglev_core.errors import MaglevError

from maglev_bringup.cli_common import (EXIT_ERROR, EXIT_USAGE, CliError, Parser, add_common,
                                       add_load_and_gains, check_delay, check_plant_values, control_rate,
                                       gains_from_args,
                                       number, number_range, positive, save_plot,
                                       vehicle_params, write_rows)

#: modules adding subcommands (``register(sub)``); they take the shared helpers from
#: :mod:`maglev_bringup.cli_common`
EXTENSIONS = ("maglev_bringup.cli_ride", "maglev_bringup.cli_history", "maglev_bringup.cli_study",
              "maglev_bringup.cli_event", "maglev_bringup.cli_beyond")


def add_train(p):
    p.add_argument("--cars", default=None, metavar="CL/CTH,CL/CTH,...",
                   help="a train: each car's C_L/C_theta, car 1 leading, or a train file "
                   "(config/train_tr08_3car.yaml); --cl/--cth are then unused")
    p.add_argument("--coupler", default=None, metavar="K/C",
                   help="the train's coupler stiffness (N/m) / damping (N s/m); default: the vehicle file's")


def _build_parser():
    top = Parser(prog="maglev", description="Vertical stability of an EMS maglev vehicle "
                 "under steady aerodynamic lift and pitching moment.")
    top.add_argument("--debug", action="store_true",
                     help="on an unexpected error, print its traceback")
    sub = top.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)

    p = sub.add_parser("critical", help="critical speed and failure mode of one configuration")
    add_load_and_gains(p)
    add_common(p)
    p.add_argument("--max-speed", type=positive("--max-speed"), default=5000.0, metavar="KMH",
                   help="top of the search when no magnet can lock (km/h)")
    add_train(p)
    p.add_argument("--magnets-out", default=None, metavar="f1m1[,f2m4...]",
                   help="the degraded vehicle: these coils open, each frame's remaining magnets share "
                        "its load (docs/faults.md)")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("degraded", help="critical speed with each single magnet out, for the default "
                                        "load cases")
    add_load_and_gains(p)
    add_common(p)
    p.add_argument("--json", action="store_true", help="print one JSON row per magnet out and load case")
    p.add_argument("--plot", metavar="FILE.png", help="save a bar chart")

    p = sub.add_parser("tables", help="the paper's Tables 1 and 2")
    add_common(p)
    p.add_argument("--control-rate", type=control_rate, default=None, metavar="HZ")
    p.add_argument("--json", action="store_true", help="print one JSON object per entry (a list)")

    p = sub.add_parser("sweep", help="critical speed versus one gain or the control rate")
    p.add_argument("--param", required=True, choices=["kp", "kd", "ki", "control-rate", "delay-samples"],
                   help="what to vary")
    p.add_argument("--values", required=True, type=number_range("--values"),
                   help="start:stop:step (inclusive) or a comma-separated list")
    add_load_and_gains(p)
    add_common(p)
    p.add_argument("--out", metavar="FILE", help="write .csv or .json (default: print a table)")
    p.add_argument("--plot", metavar="FILE.png", help="save a plot")
    add_train(p)

    p = sub.add_parser("locus", help="closed-loop eigenvalues versus speed")
    p.add_argument("--speeds", required=True, type=number_range("--speeds"), metavar="KMH",
                   help="speeds in km/h: start:stop:step or a list")
    add_load_and_gains(p)
    add_common(p)
    p.add_argument("--out", metavar="FILE", help="write .csv or .json")
    p.add_argument("--plot", metavar="FILE.png", help="save a plot")
    p.add_argument("--kind", choices=["locus", "max_real"], default="locus",
                   help="root locus (Figs. 7-9) or largest real part vs speed (Fig. 2)")
    add_train(p)

    p = sub.add_parser("response", help="linear time history after the z_b1 = 0.1 mm disturbance")
    p.add_argument("--speed", required=True, type=number("--speed"), metavar="KMH")
    add_load_and_gains(p)
    add_common(p)
    p.add_argument("--duration", type=positive("--duration"), default=10.0, metavar="S")
    p.add_argument("--dt", type=positive("--dt"), default=1e-3, metavar="S",
                   help="output step for continuous control (ignored when sampled)")
    p.add_argument("--magnet", default="5", help="magnet number 1..16 or f{j}m{k} for --plot")
    p.add_argument("--out", metavar="FILE", help="write .csv or .json")
    p.add_argument("--plot", metavar="FILE.png", help="save a plot")
    add_train(p)

    p = sub.add_parser("run", help="run a scenario over ROS 2 (plant, aero, controllers)")
    p.add_argument("scenario", help="scenario YAML (see config/scenarios/)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (summary.json, logs)")
    p.add_argument("--json", action="store_true", help="print summary.json instead of a digest")
    p.add_argument("--domain-id", type=int, default=None, metavar="N",
                   help="ROS domain of the nodes (default: ROS_DOMAIN_ID, 0 when unset)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace run files in --out that an earlier maglev run did not mark as its own")
    p.add_argument("--live", type=int, metavar="PORT", default=None,
                   help="serve the run to Foxglove on ws://127.0.0.1:PORT while it runs (0: a free "
                        "port, said on stdout and in summary.json); open config/foxglove/maglev_layout.json")

    p = sub.add_parser("analyze", help="report and plots of a recorded MCAP log")
    p.add_argument("log", help="the .mcap file or its bag directory")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (report.json, report.md, PNGs)")
    p.add_argument("--params", metavar="YAML", help="vehicle parameter file (default: TR08 of the paper)")
    p.add_argument("--window", type=positive("--window"), metavar="S",
                   help="judge the last S seconds (default: 30 %% of a speed ramp, at most 6 s)")
    p.add_argument("--namespace", metavar="NS", help="which vehicle, when the log holds several")
    p.add_argument("--car", type=int, metavar="I", help="a train's log: car I only (default: every car, "
                   "and the train's outcome)")
    p.add_argument("--no-plots", action="store_true", help="write the report only")
    p.add_argument("--quiet", action="store_true", help="no progress and no digest")
    p.add_argument("--json", action="store_true", help="print report.json")
    # subcommands that live in modules of their own: each has register(sub) that adds its
    # parser(s) with set_defaults(func=...)
    for module in EXTENSIONS:
        importlib.import_module(module).register(sub)
    return top


# ---------------------------------------------------------------------------
def _describe(r) -> str:
    if r.critical_speed_kmh is None:
        head = f"stable up to {r.max_speed_kmh:g} km/h"
    else:
        head = f"critical speed {r.critical_speed_kmh:.1f} km/h: {r.mode.replace('_', ' ')}"
    lines = [head, f"  criterion: {r.criterion}"]
    if r.eigenvalue is not None:
        ev = r.eigenvalue.value
        lines.append(f"  crossing eigenvalue: {ev.real:+.4g} {ev.imag:+.4f}j 1/s "
                     f"({r.eigenvalue.frequency_hz:.3f} Hz)")
    if r.magnet_lock_speed_kmh is not None:
        lines.append(f"  magnet lock (F_m0 <= 0, Eq. 14) would occur at "
                     f"{r.magnet_lock_speed_kmh:.1f} km/h ({r.locked_magnet})")
    rate = f"sampled at {r.control_rate_hz:g} Hz" if r.control_rate_hz else "continuous control"
    if r.delay_samples:
        rate += f", computation delay {r.delay_samples} sample{'s' if r.delay_samples > 1 else ''}"
    lines.append(f"  C_L = {r.cl:g}, C_theta = {r.cth:g}, {_gains_text(r.gains)}, {rate}")
    return "\n".join(lines)


def _gains_text(gains) -> str:
    from maglev_core.model import Gains, simplify_gains
    g = simplify_gains(gains)
    if isinstance(g, Gains):
        return f"kp = {g.kp:g}, kd = {g.kd:g}, ki = {g.ki:g}"
    return f"gains per frame: {g}"


def _train_of(args, params):
    from maglev_core.errors import ParameterError
    from maglev_core.model.train import cars_from_file, parse_cars, train_from
    k = c = None
    if args.cars.endswith((".yaml", ".yml")):
        cars, k, c = cars_from_file(args.cars)
    else:
        cars = parse_cars(args.cars)
    if args.coupler is not None:
        bits = args.coupler.split("/")
        try:
            k, c = float(bits[0]), float(bits[1])
            if len(bits) != 2:
                raise ValueError
        except (ValueError, IndexError):
            raise ParameterError(f"--coupler: expected K/C (N/m / N s/m), got {args.coupler!r}") from None
    return train_from(params, cars, k, c)


def cmd_critical_train(args, params):
    from maglev_core.analysis.train import train_critical_speed
    train = _train_of(args, params)
    g = gains_from_args(args)
    check_delay(args)
    r = train_critical_speed(params, train, g, args.control_rate, args.delay_samples, args.max_speed)
    out = r.to_dict()
    if args.json:
        print(jsonio.dumps(out, indent=1))
        return 0
    if r.critical_speed_kmh is None:
        print(f"train of {r.n_cars} cars: stable up to {r.max_speed_kmh:g} km/h")
    else:
        f = "" if r.frequency_hz is None else f", {r.frequency_hz:.3f} Hz"
        print(f"train of {r.n_cars} cars: critical speed {r.critical_speed_kmh:.1f} km/h: "
              f"{r.mode.replace('_', ' ')} (car {r.car}, frame {r.frame}{f})")
    locks = ", ".join("never" if v is None else f"{v:.1f}" for v in r.magnet_lock_speeds_kmh)
    print(f"  magnet lock per car (km/h): {locks}")
    print(f"  cars (C_L/C_theta): {', '.join(f'{a:g}/{b:g}' for a, b in r.cars)}; coupler "
          f"{r.coupler_stiffness:g} N/m, {r.coupler_damping:g} N s/m; "
          + (f"sampled at {r.control_rate_hz:g} Hz" if r.control_rate_hz else "continuous control"))
    return 0


def cmd_critical(args):
    from maglev_core.analysis.search import CriticalSpeedSolver
    params = vehicle_params(args)
    if args.cars is not None:
        if args.magnets_out:
            from maglev_core.errors import ParameterError
            raise ParameterError("--magnets-out: the degraded vehicle is the lone car's (not with --cars)")
        return cmd_critical_train(args, params)
    if args.coupler is not None:
        from maglev_core.errors import ParameterError
        raise ParameterError("--coupler: only with --cars (a train)")
    from maglev_core.model.degraded import magnet_names_of, parse_magnets_out
    out = magnet_names_of(params, parse_magnets_out(params, args.magnets_out or ""))
    solver = CriticalSpeedSolver(params, max_speed_kmh=args.max_speed, magnets_out=out)
    g = gains_from_args(args)
    check_delay(args)
    r = solver.critical_speed(args.cl, args.cth, g, args.control_rate, args.delay_samples)
    out = r.to_dict()
    if args.control_rate:
        c = solver.critical_speed(args.cl, args.cth, g, None)
        out["continuous_critical_speed_kmh"] = c.critical_speed_kmh
        out["continuous_mode"] = c.mode
    if args.json:
        print(jsonio.dumps(out, indent=1))
    else:
        print(_describe(r))
        if r.magnets_out:
            print(f"  magnets out: {', '.join(r.magnets_out)} (their frames' loads shared by the "
                  "remaining magnets, docs/faults.md)")
        if args.control_rate:
            cs = out["continuous_critical_speed_kmh"]
            print(f"  continuous control: {'stable' if cs is None else format(cs, '.1f') + ' km/h'}"
                  f" ({out['continuous_mode'].replace('_', ' ')})")
    return 0


def cmd_degraded(args):
    from maglev_core.analysis.degraded import single_magnet_table
    check_delay(args)
    if args.cl or args.cth:
        raise CliError("--cl/--cth: the degraded table has its own load cases (C_L 0.6, +-1; C_theta +-1)")
    t = single_magnet_table(vehicle_params(args), gains_from_args(args), args.control_rate,
                            args.delay_samples)
    if args.plot:
        save_plot(t.plot(), args.plot)
    if args.json:
        print(jsonio.dumps(t.to_dicts(), indent=1))
    else:
        print(t.format())
    return 0


def cmd_tables(args):
    from maglev_core.analysis.sweeps import format_tables, paper_tables, table_rows
    entries = paper_tables(vehicle_params(args), args.control_rate)
    if args.json:
        print(jsonio.dumps(table_rows(entries), indent=1))
    else:
        print(format_tables(entries))
    return 0


def cmd_sweep(args):
    from maglev_core.analysis.sweeps import critical_speed_sweep
    param = {"control-rate": "control_rate_hz", "delay-samples": "delay_samples"}.get(args.param, args.param)
    if param in ("control_rate_hz", "delay_samples"):
        check_plant_values("--values", param, args.values)
    if param == "delay_samples":
        if not args.control_rate:
            raise CliError("maglev sweep: --param delay-samples needs --control-rate")
    else:
        check_delay(args)
    params = vehicle_params(args)
    if args.cars is None and args.coupler is not None:
        raise CliError("--coupler: only with --cars (a train)")
    res = critical_speed_sweep(params, param, args.values, args.cl, args.cth,
                               gains_from_args(args), args.control_rate,
                               delay_samples=args.delay_samples,
                               train=None if args.cars is None else _train_of(args, params))
    rows = res.to_rows()
    if args.out:
        write_rows(args.out, rows)
    else:
        print(f"{param:>16} {'critical km/h':>14}  mode")
        for v, r in zip(res.values, res.results):
            cs = "-" if r.critical_speed_kmh is None else f"{r.critical_speed_kmh:.2f}"
            print(f"{v:16g} {cs:>14}  {r.mode}")
    if args.plot:
        save_plot(res.plot(), args.plot)
    return 0


def cmd_locus(args):
    from maglev_core.analysis.sweeps import eigenvalue_locus
    if any(v < 0 for v in args.speeds):
        raise CliError("--speeds: speeds must be non-negative (km/h)")
    check_delay(args)
    params = vehicle_params(args)
    if args.cars is not None:
        from maglev_core.analysis.sweeps import train_locus
        res = train_locus(params, _train_of(args, params), args.speeds, gains_from_args(args),
                          args.control_rate, args.delay_samples)
    else:
        if args.coupler is not None:
            raise CliError("--coupler: only with --cars (a train)")
        res = eigenvalue_locus(params, args.speeds, args.cl, args.cth,
                               gains_from_args(args), args.control_rate, args.delay_samples)
    if args.out:
        write_rows(args.out, res.to_rows())
    else:
        print(f"{'speed km/h':>10} {'max real 1/s':>14} {'min F_m0 N':>12}")
        for v, m, f in zip(res.speeds_kmh, res.largest_real_part, res.min_magnet_force):
            print(f"{v:10g} {m:14.5g} {f:12.1f}")
    if args.plot:
        save_plot(res.plot(kind=args.kind), args.plot)
    return 0


def cmd_response(args):
    from maglev_core.analysis.response import linear_response
    params = vehicle_params(args)
    train = None if args.cars is None else _train_of(args, params)
    if train is None and args.coupler is not None:
        raise CliError("--coupler: only with --cars (a train)")
    if train is not None and train.n_cars > 1:
        from maglev_core.analysis.train import magnet_names
        names, form = magnet_names(params, train.n_cars), "car{i}/f{j}m{k}"
    else:
        names, form = tuple(params.magnet_names()), "f{j}m{k}"
    magnet = args.magnet
    if magnet.isdigit():
        magnet = int(magnet)
        if not 1 <= magnet <= len(names):
            raise CliError(f"--magnet: expected 1..{len(names)} or {form}, got {args.magnet!r}")
    elif magnet not in names:
        if train is not None and train.n_cars > 1 and magnet in params.magnet_names():
            magnet = f"car1/{magnet}"          # the front car's, as for one car
        else:
            raise CliError(f"--magnet: expected 1..{len(names)} or {form}, got {args.magnet!r}")
    try:
        check_delay(args)
        if train is not None:
            from maglev_core.analysis.train import train_response
            res = train_response(params, train, args.speed, gains_from_args(args), args.duration, args.dt,
                                 args.control_rate, args.delay_samples)
        else:
            res = linear_response(params, args.speed, args.cl, args.cth, gains_from_args(args),
                                  args.duration, args.dt, args.control_rate,
                                  delay_samples=args.delay_samples)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.out:
        write_rows(args.out, res.to_rows())
    else:
        print(f"magnet {magnet}: envelope growth rate {res.envelope_growth_rate(magnet):+.4f} 1/s, "
              f"{res.sign_changes(magnet)} zero crossings in {args.duration:g} s")
    if args.plot:
        save_plot(res.plot(magnets=(magnet,)), args.plot)
    return 0


def _port(v: int) -> int:
    if not 0 <= v <= 65535:
        raise CliError(f"maglev run: --live {v}: expected a TCP port 0..65535")
    return v


def cmd_run(args):
    from maglev_core.errors import ScenarioError
    from maglev_bringup.runner import RunError, format_summary, run_scenario
    try:
        summary = run_scenario(args.scenario, args.out, quiet=args.json,
                               domain_id=getattr(args, "domain_id", None), overwrite=args.overwrite,
                               live=None if args.live is None else {"port": _port(args.live)})
    except (ScenarioError, RunError) as exc:
        raise CliError(f"maglev run: {exc}") from None
    print(jsonio.dumps(summary, indent=1) if args.json else format_summary(summary))
    return 130 if summary.get("interrupted") else 0


def cmd_analyze(args):
    from maglev_core.modes import STABLE
    from maglev_log.mcap_log import LogError
    from maglev_log.report import analyze_log_file, progress_printer
    try:
        rep, files = analyze_log_file(args.log, args.out, vehicle_file=args.params,
                                      plots=not args.no_plots, window_s=args.window,
                                      namespace=args.namespace, car=args.car,
                                      progress=None if args.quiet else progress_printer())
    except LogError as exc:
        raise CliError(f"maglev analyze: {exc}") from None
    if args.json:
        print(rep.to_json())
    elif not args.quiet:
        def f(v, fmt="{:.1f}"):
            return "-" if v is None else fmt.format(v)
        car = getattr(rep, "failure_car", None)
        print(f"{rep.log}: {rep.failure_mode.replace('_', ' ')}" + (f" (car {car})" if car else "")
              + ("" if rep.failure_mode == STABLE else
                 f" from t = {f(rep.onset_time_s, '{:.2f}')} s at {f(rep.onset_speed_kmh)} km/h")
              + f"; growth {f(rep.growth_rate_per_s, '{:+.4f}')} 1/s, {f(rep.frequency_hz, '{:.2f}')} Hz")
        if getattr(rep, "measured_outcome", None):
            from maglev_core.analysis.records import outcome_text
            print(f"  past the boundary: {outcome_text(rep.measured_outcome)}")
        for fault in getattr(rep, "faults", None) or []:
            est = "" if fault["estimate"] is None else f", estimate {fault['estimate'] * 1e3:+.3f} mm"
            print(f"  fault: {fault['kind'].replace('_', ' ')} of {fault['part']} at "
                  f"t = {fault['detected_t_s']:.3f} s{est}")
        for name, r in ((rep.ride or {}).get("points") or {}).items():
            print(f"  ride at the car body's {name}: W_z {r['sperling_wz']:.3f}, ISO a_w "
                  f"{r['iso_aw_mps2']:.4f} m/s^2, acceleration RMS {r['accel_rms_mps2']:.4f} m/s^2")
        for name, path in files.items():
            print(f"  {name}: {path}")
    return 0


COMMANDS = {"run": cmd_run, "analyze": cmd_analyze, "critical": cmd_critical, "degraded": cmd_degraded, "tables": cmd_tables, "sweep": cmd_sweep,
            "locus": cmd_locus, "response": cmd_response}


def main(argv=None) -> int:
    parser = _build_parser()
    args = None
    try:
        args = parser.parse_args(argv)
        if not args.command:
            parser.print_help()
            return EXIT_USAGE
        func = getattr(args, "func", None) or COMMANDS[args.command]
        return func(args) or 0
    except CliError as exc:
        print(f"{exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130
    except MaglevError as exc:      # bad input (a file, a key, a value): the message names it
        print(f"{_command(args)}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except (FileNotFoundError, PermissionError) as exc:
        print(f"{_command(args)}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:  # noqa: BLE001 - anything else is a bug: exit 1, never silent
        if args is not None and getattr(args, "debug", False):
            import traceback
            traceback.print_exc()
        print(f"{_command(args)}: internal error: {type(exc).__name__}: {exc}"
              + ("" if getattr(args, "debug", False) else " (run with --debug for the traceback)"),
              file=sys.stderr)
        return EXIT_ERROR


def _command(args) -> str:
    """``maglev CMD`` of the parsed ``args`` (``maglev`` before a command is known)."""
    return f"maglev {getattr(args, 'command', '') or ''}".strip()


if __name__ == "__main__":
    sys.exit(main())
