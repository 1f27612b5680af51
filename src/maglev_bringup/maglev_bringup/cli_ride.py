"""``maglev ride``: ride quality over an irregular guideway, beside the critical speed.

Examples::

    maglev ride --speeds 100:500:20 --spectrum german_high --band 1:200 --cl 0.6 \\
        --plot wz.png --plot-psd psd.png
    maglev ride --json --speed 430 --sine 100:0.001
    maglev ride --json --speed 430 --spectrum german_low --band 1:200 --control-rate 1000

Conventions (docs/guideway.md): guideway displacement r and heave positive
downward, gap delta0 + s - r, magnet n meets the profile at X = v t + x_n.
"""
from __future__ import annotations

import argparse
import math

from maglev_core import jsonio
from maglev_bringup.cli_common import (CliError, add_common, add_load_and_gains, check_delay,
                                       gains_from_args, number, number_range, positive, save_plot,
                                       vehicle_params, write_rows)


def _pair(name, positive_first=True):
    def parse(text):
        parts = text.split(":")
        try:
            a, b = (float(p) for p in parts)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} expects A:B (two numbers), got {text!r}") from None
        if not (math.isfinite(a) and math.isfinite(b)):
            raise argparse.ArgumentTypeError(f"{name} expects finite numbers, got {text!r}")
        if positive_first and a <= 0:
            raise argparse.ArgumentTypeError(f"{name}: the first number must be positive, got {text!r}")
        return a, b
    return parse


def _band(text):
    a, b = _pair("--band")(text)
    if not b > a:
        raise argparse.ArgumentTypeError(f"--band expects MIN_M:MAX_M with 0 < MIN < MAX, got {text!r}")
    return a, b


def register(sub):
    p = sub.add_parser("ride", help="ride quality (W_z, ISO 2631 a_w, acceleration RMS) over a "
                                    "random guideway, against speed, beside the critical speed")
    sp = p.add_mutually_exclusive_group()
    sp.add_argument("--speeds", type=number_range("--speeds"), default=None, metavar="START:STOP:STEP",
                    help="speeds in km/h (default 100:600:25)")
    sp.add_argument("--speed", type=positive("--speed"), default=None, metavar="KMH",
                    help="one speed (with --json: the numbers of that speed)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--spectrum", choices=("german_low", "german_high"), default=None,
                     help="German high-speed spectrum, low or high disturbance (default german_low)")
    src.add_argument("--psd-table", metavar="FILE", default=None,
                     help="a PSD table (omega_rad_per_m|wavelength_m|cycles_per_m, psd_m2_per_rad_per_m)")
    src.add_argument("--sine", type=_pair("--sine"), default=None, metavar="WAVELENGTH_M:AMPLITUDE_M",
                     help="one guideway sinusoid instead of a spectrum: steady-state amplitudes")
    p.add_argument("--band", type=_band, default=(1.0, 200.0), metavar="MIN_M:MAX_M",
                   help="wavelength band of the spectrum, m (default 1:200)")
    p.add_argument("--scale", type=number("--scale"), default=1.0,
                   help="amplitude scale of the spectrum (PSD x scale^2)")
    p.add_argument("--lines", type=int, default=2000, help="spectral lines over the band (default 2000)")
    p.add_argument("--record-s", type=positive("--record-s"), default=5.0, metavar="S",
                   help="analysis record of the Sperling index (harmonics every 1/S Hz; default 5)")
    p.add_argument("--point", choices=("centre", "front", "rear"), default="centre",
                   help="car-body point of the plots (default centre)")
    add_load_and_gains(p)
    add_common(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--out", metavar="FILE", help="write the table as .csv or .json")
    p.add_argument("--plot", metavar="FILE.png", help="W_z against speed, critical speed marked")
    p.add_argument("--plot-psd", metavar="FILE.png", help="car-body acceleration PSD at some speeds")
    p.set_defaults(func=cmd_ride)


def _loop_dict(args, gains):
    return {"cl": args.cl, "cth": args.cth, "gains": gains.to_dict() if hasattr(gains, "to_dict") else
            {"kp": gains.kp, "kd": gains.kd, "ki": gains.ki},
            "control_rate_hz": args.control_rate, "delay_samples": args.delay_samples}


def cmd_ride(args):
    from maglev_core.ride import guideway as gw
    from maglev_core.ride import quality as ride
    check_delay(args)
    if args.lines < 1 or args.lines > 100000:
        raise CliError(f"maglev ride: --lines expects 1..100000, got {args.lines}")
    params = vehicle_params(args)
    gains = gains_from_args(args)
    rate, d = args.control_rate, args.delay_samples
    try:
        if args.sine:
            return _sine(args, params, gains, ride)
        if args.psd_table:
            spectrum = gw.load_psd_table(args.psd_table)
        else:
            spectrum = gw.spectrum_by_name(args.spectrum or "german_low")
        if args.speed is not None:
            r = ride.ride_at_speed(params, args.speed, args.cl, args.cth, gains, spectrum, args.band,
                                   args.lines, args.scale, rate, d, record_s=args.record_s)
            out = {**r.to_dict(), "spectrum": spectrum.name, "band_m": list(args.band), "scale": args.scale,
                   "lines": args.lines, **_loop_dict(args, gains)}
            if args.json:
                print(jsonio.dumps(out, indent=1))
            else:
                _print_rows([r], None)
            if args.plot_psd:
                save_plot(r.plot(), args.plot_psd)
            if args.out:
                write_rows(args.out, [r.to_dict()])
            return 0
        speeds = args.speeds or [100.0 + 25.0 * i for i in range(21)]
        table = ride.ride_table(params, speeds, args.cl, args.cth, gains, spectrum, args.band, args.lines,
                                args.scale, rate, d, record_s=args.record_s)
    except gw.GuidewayError as exc:
        raise CliError(f"maglev ride: {exc}") from None
    if args.json:
        print(jsonio.dumps({**table.to_dict(), "scale": args.scale, "lines": args.lines,
                          **_loop_dict(args, gains)}, indent=1, default=_jd))
    else:
        _print_rows(table.rows, table)
    if args.out:
        write_rows(args.out, table.to_rows())
    if args.plot:
        save_plot(table.plot(point=args.point), args.plot)
    if args.plot_psd:
        save_plot(table.plot_psd(point=args.point), args.plot_psd)
    return 0


def _jd(o):
    if hasattr(o, "to_dict"):
        return o.to_dict()
    return str(o)


def _fmt(v, f="{:.4f}"):
    return "unstable" if v is None else f.format(v)


def _print_rows(rows, table):
    if table is not None:
        c = table.critical_speed_kmh
        mode = getattr(table.critical, "mode", "")
        print("critical speed: " + ("none below the search limit" if c is None else
                                    f"{c:.1f} km/h ({str(mode).replace('_', ' ')})"))
    print(f"{'km/h':>7} {'point':>7} {'a_rms m/s2':>11} {'W_z':>7} {'ISO a_w':>9}")
    for r in rows:
        for name, ix in r.indices.items():
            print(f"{r.speed_kmh:7.1f} {name:>7} {_fmt(ix and ix.accel_rms_mps2):>11} "
                  f"{_fmt(ix and ix.sperling_wz, '{:.3f}'):>7} {_fmt(ix and ix.iso_aw_mps2):>9}")


def _sine(args, params, gains, ride):
    wl, amp = args.sine
    speeds = [args.speed] if args.speed is not None else (args.speeds or [100.0 + 25.0 * i for i in range(21)])
    res = [ride.sine_ride(params, s, args.cl, args.cth, gains, wl, amp, args.control_rate, args.delay_samples)
           for s in speeds]
    rows = [r.to_dict() for r in res]
    if args.json:
        out = {**rows[0], **_loop_dict(args, gains)} if args.speed is not None else \
            {"rows": rows, **_loop_dict(args, gains)}
        print(jsonio.dumps(out, indent=1))
    else:
        print(f"guideway sinusoid: wavelength {wl:g} m, amplitude {amp * 1e3:g} mm")
        print(f"{'km/h':>7} {'f Hz':>7} {'centre':>9} {'front':>9} {'rear':>9}  (acceleration amplitude, m/s^2)")
        for r in res:
            a = r.accel_amplitude_mps2
            print(f"{r.speed_kmh:7.1f} {r.freq_hz:7.3f} {_fmt(a['centre']):>9} {_fmt(a['front']):>9} "
                  f"{_fmt(a['rear']):>9}")
    if args.out:
        write_rows(args.out, rows)
    if args.plot or args.plot_psd:
        raise CliError("maglev ride: --plot/--plot-psd need a spectrum (not --sine)")
    return 0
