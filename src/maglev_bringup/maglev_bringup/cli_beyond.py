"""``maglev beyond``: what the nonlinear vehicle does near and past its critical speed.

Examples::

    maglev beyond --cl 0.6 --kp 1800 --kd 200 --control-rate 1000 --around 0.9:1.2:0.05 \\
        --disturbance-mm 0.1,1,3 --json
    maglev beyond --cl -0.6 --kp 1400 --kd 160 --speeds 700:800:25 --plot beyond.png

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
    add_outputs(p, "write the points, .csv or .json", "the bifurcation diagram")
    p.set_defaults(func=cmd_beyond)


def cmd_beyond(args):
    from maglev_core.analysis.beyond import MAX_S, beyond
    from maglev_core.model import Gains
    params = vehicle_params(args)
    check_delay(args)
    gains = gains_from_args(args)
    if not isinstance(gains, Gains):
        raise CliError("maglev beyond: --frame-gains: the nonlinear loop takes uniform --kp/--kd/--ki")
    rate = args.control_rate or PLANT.default("control_rate_hz")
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
        print(f"critical speed {'-' if v is None else f'{v:.1f}'} km/h ({res.mode}) at {rate:g} Hz; "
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
