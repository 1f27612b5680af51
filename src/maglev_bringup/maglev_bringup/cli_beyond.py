"""``maglev beyond``: what the nonlinear vehicle does near and past its critical speed.

Examples::

    maglev beyond --cl 0.6 --kp 1800 --kd 200 --control-rate 1000 --around 0.9:1.2:0.05 \\
        --disturbance-mm 0.1,1,3 --json
    maglev beyond --cl -0.6 --kp 1400 --kd 160 --speeds 700:800:25 --plot beyond.png
    maglev outcome-map --kp 1000:3000:100 --around 0.9:1.1:0.01 --cl 0.6 --kd 200 \
        --disturbance-mm 0.1,1,3 --out outcome.nc --plot outcome.png --json

Conventions and the settling criteria: docs/beyond.md.
"""
from __future__ import annotations

import argparse
import math

from maglev_core import jsonio
from maglev_bringup.cli_common import (CliError, add_common, add_load_and_gains, add_outputs, check_delay,
                                       gains_from_args, number_range, positive, save_plot,
                                       vehicle_params, write_rows)
from maglev_sim.plant_params import PLANT


def _mm_list(text):
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--disturbance-mm expects numbers in mm, comma-separated, "
                                         f"got {text!r}") from None
    if not vals or not all(math.isfinite(v) and v >= 0 for v in vals):
        raise argparse.ArgumentTypeError(f"--disturbance-mm expects finite numbers >= 0 mm, got {text!r}")
    return vals


def register(sub):
    p = sub.add_parser("beyond", help="the nonlinear outcome near and past the critical speed: decays, "
                                      "limit cycle, contact or drift; the kind of bifurcation")
    sp = p.add_mutually_exclusive_group(required=True)
    sp.add_argument("--around", type=number_range("--around"), default=None, metavar="START:STOP:STEP",
                    help="speeds as fractions of the loop's own critical speed, e.g. 0.9:1.1:0.01")
    sp.add_argument("--speeds", type=number_range("--speeds"), default=None, metavar="KMH",
                    help="absolute speeds (km/h): start:stop:step or a list")
    p.add_argument("--disturbance-mm", type=_mm_list, default=[0.1], metavar="D,D,...",
                   help="initial heave of frame 1 (mm), each a run; default 0.1")
    add_load_and_gains(p)
    add_common(p)
    p.add_argument("--max-time", type=positive("--max-time"), default=None, metavar="S",
                   help="the longest run before an outcome is called unsettled (s of sim time; default 120)")
    p.add_argument("--continuous", action="store_true",
                   help="the continuous loop (the law in every RK4 stage) instead of the sampled one "
                        "(default: --control-rate, else the plant's 1000 Hz)")
    add_outputs(p, "write the points, .csv or .json", "the bifurcation diagram")
    p.set_defaults(func=cmd_beyond)

    from maglev_bringup.cli_study import _add_engine, _value_or_range
    p = sub.add_parser("outcome-map", help="the nonlinear outcome over two of the gains, the speed and C_L "
                                           "(and the disturbance), on local processes or Dask")
    for dim, flag, default in OUTCOME_FLAGS:
        p.add_argument(flag, dest=f"map_{dim}", type=_value_or_range(flag), default=None,
                       metavar="V|START:STOP:STEP",
                       help=f"{dim}: a number (fixed) or START:STOP:STEP / a,b,c (swept)"
                            + (f"; default {default:g}" if default is not None else ""))
    p.add_argument("--disturbance-mm", type=_mm_list, default=[0.1], metavar="D,D,...",
                   help="initial heaves of frame 1 (mm): the last dimension; default 0.1")
    p.add_argument("--control-rate", type=positive("--control-rate"), default=None, metavar="HZ",
                   help=f"control rate (default {PLANT.default('control_rate_hz'):g} Hz)")
    p.add_argument("--delay-samples", type=int, default=0, metavar="D",
                   help="computation delay in control periods (default 0)")
    p.add_argument("--continuous", action="store_true",
                   help="the continuous loop (the law in every RK4 stage) instead of the sampled one")
    p.add_argument("--max-time", type=positive("--max-time"), default=None, metavar="S",
                   help="the longest run before an outcome is called unsettled (s of sim time; default 120)")
    add_common(p)
    p.add_argument("--out", metavar="FILE.nc", help="write the map (.nc netCDF3, or .zarr)")
    p.add_argument("--table", metavar="FILE", help="write the map as a table (.csv or .json)")
    p.add_argument("--plot", metavar="FILE.png", help="outcome regions, one panel per disturbance")
    p.add_argument("--no-resume", action="store_true",
                   help="ignore partial results next to --out and start afresh")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    _add_engine(p)
    p.set_defaults(func=cmd_outcome_map)


#: outcome-map flag -> dimension (maglev_core.study.outcome_map.OUTCOME_AXES), with its default
OUTCOME_FLAGS = (("kp", "--kp", 1800.0), ("kd", "--kd", 200.0), ("ki", "--ki", 0.0), ("cl", "--cl", 0.0),
                 ("cth", "--cth", 0.0), ("speed_kmh", "--speed", None), ("speed_ratio", "--around", None))


def cmd_beyond(args):
    from maglev_core.analysis.beyond import MAX_S, beyond
    from maglev_core.model import Gains
    params = vehicle_params(args)
    check_delay(args)
    gains = gains_from_args(args)
    if not isinstance(gains, Gains):
        raise CliError("maglev beyond: --frame-gains: the nonlinear loop takes uniform --kp/--kd/--ki")
    rate = _rate(args)
    res = beyond(params, args.cl, args.cth, gains, rate,
                 speeds_kmh=None if args.speeds is None else list(args.speeds),
                 around=None if args.around is None else list(args.around),
                 disturbances_mm=args.disturbance_mm, delay_samples=args.delay_samples,
                 max_s=args.max_time or MAX_S)
    if args.out:
        write_rows(args.out, [p.to_dict() for p in res.points])
    if args.plot:
        save_plot(res.plot(), args.plot)
    if args.json:
        print(jsonio.dumps(res.to_dict(), indent=1))
    elif not args.out:
        v = res.critical_speed_kmh
        print(f"critical speed {'-' if v is None else f'{v:.1f}'} km/h ({res.mode}), "
              f"{'continuous loop' if rate is None else f'{rate:g} Hz'}; "
              f"bifurcation: {res.bifurcation}")
        for p in res.points:
            extra = {"limit_cycle": f"amplitude {p.amplitude_mm or 0:.3f} mm at {p.frequency_hz or 0:.2f} Hz",
                     "contact": f"t = {p.contact_time_s:.2f} s, {p.magnet}" if p.contact_time_s else "",
                     "drifts": (f"contact t = {p.contact_time_s:.2f} s, {p.magnet}" if p.contact_time_s else
                                f"{p.magnet} lost its hold at t = {p.departure_time_s:.2f} s"
                                if p.departure_time_s else ""),
                     "decays": ""}[p.outcome]
            print(f"  {p.speed_kmh:7.1f} km/h  {p.disturbance_mm:6.3f} mm  {p.outcome:11s} "
                  f"{'' if p.settled else '(unsettled after %.0f s) ' % p.sim_time_s}{extra}")
    return 0


def _outcome_spec(args):
    from maglev_core.study.outcome_map import OutcomeMapSpec
    axes, fixed = [], {}
    for dim, flag, _ in OUTCOME_FLAGS:
        v = getattr(args, f"map_{dim}")
        if v is None:
            continue
        kind, val = v
        if kind == "swept":
            axes.append((dim, tuple(val)))
        else:
            fixed[dim] = val
    if args.map_speed_kmh is not None and args.map_speed_ratio is not None:
        raise CliError("maglev outcome-map: give --speed (km/h) or --around (fractions of each point's "
                       "critical speed), not both")
    if args.map_speed_kmh is None and args.map_speed_ratio is None:
        raise CliError("maglev outcome-map: give the speed: --speed KMH or --around FRACTION "
                       "(a number or START:STOP:STEP)")
    if not axes:
        raise CliError("maglev outcome-map: sweep one or two parameters, e.g. --kp 1000:3000:100 "
                       "--around 0.9:1.1:0.01")
    if len(axes) > 2:
        raise CliError(f"maglev outcome-map: at most two swept parameters, got {', '.join(a for a, _ in axes)}")
    size = len(args.disturbance_mm)
    for _, v in axes:
        size *= len(v)
    if size > 1_000_000:
        raise CliError(f"maglev outcome-map: {size} points is too many (max 1 000 000)")
    try:
        return OutcomeMapSpec(tuple(axes), tuple(args.disturbance_mm), tuple(fixed.items()),
                              _rate(args), args.delay_samples, args.max_time or _max_s())
    except ValueError as exc:
        raise CliError(f"maglev outcome-map: {exc}") from None


def _rate(args):
    """The loop's control rate (Hz), or None with --continuous."""
    if args.continuous:
        if args.control_rate:
            raise CliError(f"maglev {args.command}: --continuous conflicts with --control-rate "
                           f"{args.control_rate:g}: drop one")
        if args.delay_samples:
            raise CliError(f"maglev {args.command}: --delay-samples {args.delay_samples} needs a sampled "
                           "loop: a continuous loop has no computation delay")
        return None
    return args.control_rate or PLANT.default("control_rate_hz")


def _max_s():
    from maglev_core.analysis.beyond import MAX_S
    return MAX_S


def cmd_outcome_map(args):
    from maglev_core.study.outcome_map import compute_outcome_map
    from maglev_bringup.cli_study import _compute, _study_output, _write_study
    spec = _outcome_spec(args)
    if args.table and not (args.table.endswith(".csv") or args.table.endswith(".json")):
        raise CliError(f"--table {args.table}: expected a .csv or .json file name")
    if args.plot and not args.plot.endswith(".png"):
        raise CliError(f"--plot {args.plot}: expected a .png file name")
    partial = _study_output(args)
    params = vehicle_params(args)
    m = _compute(args, compute_outcome_map, params, spec, chunk_size=args.chunk_size,
                 partial_dir=partial, progress=args.progress)
    _write_study(args, m)
    summary = {"dims": list(spec.dims), "shape": list(spec.shape), "points": spec.size,
               "engine": m.info["engine"], "chunks": m.info["chunks"],
               "resumed_chunks": m.info["resumed_chunks"], "worker_cpu_s": m.info["worker_cpu_s"],
               "outcome_counts": m.counts(), "unsettled": int(((m.arrays["settled"] == 0)
                                                               & (m.arrays["outcome"] < 4)).sum()),
               "out": args.out}
    if args.json:
        print(jsonio.dumps(summary, indent=1))
    else:
        print(f"outcome map over {' x '.join(f'{d} ({n})' for d, n in zip(spec.dims, spec.shape))}: "
              f"{spec.size} points on {m.info['engine']}, {m.info['chunks']} chunks"
              + (f" ({m.info['resumed_chunks']} resumed)" if m.info["resumed_chunks"] else ""))
        print("  outcomes: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in summary["outcome_counts"].items() if v)
              + (f" ({summary['unsettled']} unsettled after {spec.max_s:g} s)" if summary["unsettled"] else ""))
        for what, path in (("map", args.out), ("table", args.table), ("plot", args.plot)):
            if path:
                print(f"  {what}: {path}")
    return 0
