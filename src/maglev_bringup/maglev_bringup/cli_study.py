"""``maglev map`` and ``maglev robust``: design studies at scale (see maglev_core.study.maps/robust).

Both run on an engine: local worker processes on all cores (default), ``--engine serial``,
or an existing Dask cluster (``--scheduler ADDRESS`` or ``DASK_SCHEDULER_ADDRESS``).
"""
from __future__ import annotations

import argparse
import math

from maglev_core import jsonio
from maglev_controller.controller_params import CONTROLLER
from maglev_bringup.cli_common import (CliError, add_common, frame_gains, number, number_range,
                                       positive, save_plot, vehicle_params, write_rows)

#: map flag -> dimension name (maglev_core.study.maps.MAP_AXES), in dimension order
MAP_FLAGS = (("kp", "--kp"), ("kd", "--kd"), ("ki", "--ki"), ("control_rate", "--control-rate"),
             ("delay_samples", "--delay-samples"), ("cl", "--cl"), ("cth", "--cth"))
MAP_DEFAULTS = {"kp": CONTROLLER.default("kp"), "kd": CONTROLLER.default("kd"), "ki": 0.0, "control_rate": None, "delay_samples": 0,
                "cl": 0.0, "cth": 0.0}


def _value_or_range(name):
    """A number (fixed) or START:STOP:STEP / a comma list (swept): -> ('fixed'|'swept', value)."""
    rng = number_range(name)
    num = number(name)

    def parse(text):
        if ":" in text or "," in text:
            return ("swept", rng(text))
        return ("fixed", num(text))
    return parse


def _load_case(text):
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--load-case expects CL,CTH (two numbers), got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise argparse.ArgumentTypeError(f"--load-case expects finite numbers, got {text!r}")
    return (a, b)


def _cut(text):
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--cut expects DIM=VALUE (e.g. kd=200), got {text!r}")
    k, v = text.split("=", 1)
    try:
        return (k.strip().replace("-", "_"), float(v))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--cut expects DIM=VALUE with a number, got {text!r}") from None


def _count(name, minimum=1):
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} expects a whole number, got {text!r}") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"{name} must be at least {minimum}, got {text!r}")
        return v
    return parse


def _add_engine(p):
    g = p.add_argument_group("execution")
    g.add_argument("--engine", choices=["local", "serial", "dask"], default=None,
                   help="local worker processes (default, all cores), serial, or dask (needs a scheduler)")
    g.add_argument("--workers", type=_count("--workers"), default=None, metavar="N",
                   help="local worker processes (default: all cores)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786 "
                        "(default: $DASK_SCHEDULER_ADDRESS when set)")
    g.add_argument("--chunk-size", type=_count("--chunk-size"), default=None, metavar="N",
                   help="points per task (default: 100-1000, about 4 tasks per worker)")
    g.add_argument("--progress", dest="progress", action="store_true", default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")
    g.add_argument("--no-progress", dest="progress", action="store_false")


def _study_output(args):
    """Check ``--out`` (.nc or .zarr, xarray installed) and return its partial-results folder
    (None without --out), emptied first with ``--no-resume``."""
    from maglev_core.study.maps import partial_dir_for
    if not args.out:
        return None
    if not (args.out.endswith(".nc") or args.out.endswith(".zarr")):
        raise CliError(f"--out {args.out}: expected a .nc (netCDF) or .zarr file name")
    try:
        import xarray  # noqa: F401
    except ImportError:
        raise CliError(f"maglev {args.command}: --out needs xarray: pip install 'maglev_core[study]'") from None
    partial = partial_dir_for(args.out)
    if args.no_resume and partial.exists():
        import shutil
        shutil.rmtree(partial)           # our own folder of finished chunks (FILE.partial)
    return partial


def _compute(args, compute, *a, **kw):
    """``compute(*a, engine=..., **kw)`` on the engine of the arguments; a missing extra, a bad
    value or a named error of the study is a CliError of the command."""
    from maglev_core.errors import MaglevError
    from maglev_core.study.engine import MissingExtra
    with _engine(args) as eng:
        try:
            return compute(*a, engine=eng, **kw)
        except (MissingExtra, ValueError, MaglevError) as exc:
            raise CliError(f"maglev {args.command}: {exc}") from None


def _write_study(args, m):
    """A study's --out (.nc/.zarr), --table (.csv/.json) and --plot."""
    if args.out:
        m.save(args.out)
    if args.table:
        write_rows(args.table, m.to_rows())
    if args.plot:
        save_plot(m.plot(), args.plot)


def _engine(args):
    from maglev_core.study.engine import MissingExtra, make_engine
    try:
        return make_engine(args.engine, args.scheduler, args.workers)
    except MissingExtra as exc:
        raise CliError(f"maglev {args.command}: {exc}") from None
    except (ValueError, OSError) as exc:
        raise CliError(f"maglev {args.command}: {exc}") from None


def register(sub):
    from maglev_bringup.cli import add_train
    p = sub.add_parser("map", help="stability map over two of kp, kd, ki, control rate, delay, C_L, C_theta")
    for dim, flag in MAP_FLAGS:
        kind = {"delay_samples": "control periods", "control_rate": "Hz"}.get(dim, "")
        p.add_argument(flag, dest=f"map_{dim}", type=_value_or_range(flag), default=None,
                       metavar="V|START:STOP:STEP",
                       help=f"{dim} {kind}: a number (fixed) or START:STOP:STEP / a,b,c (swept); "
                            f"default {MAP_DEFAULTS[dim] if MAP_DEFAULTS[dim] is not None else 'continuous'}")
    p.add_argument("--frame-gains", type=frame_gains, default=None,
                   metavar="KP/KD[/KI],x4", help="fixed gains of frames 1 to 4 (then sweep load or rate)")
    p.add_argument("--load-case", action="append", type=_load_case, default=None, metavar="CL,CTH",
                   help="a load case (repeat for several: a load_case dimension and a worst-case plot)")
    p.add_argument("--operating-speed", type=positive("--operating-speed"), default=None,
                   metavar="KMH", help="add margin_kmh = critical speed - this, and its contour")
    p.add_argument("--max-speed", type=positive("--max-speed"), default=5000.0, metavar="KMH",
                   help="top of the search when no magnet can lock (km/h)")
    add_common(p)
    add_train(p)      # --cars/--coupler: every point is the train's critical speed
    p.add_argument("--out", metavar="FILE.nc", help="write the map (.nc netCDF3, or .zarr)")
    p.add_argument("--table", metavar="FILE", help="write the map as a table (.csv or .json)")
    p.add_argument("--plot", metavar="FILE.png", help="mode regions and critical-speed contours")
    p.add_argument("--cut", type=_cut, action="append", default=None, metavar="DIM=VALUE",
                   help="with --cut-plot: a 1-D cut (e.g. kd=200 of a kp-kd map: the paper's Fig. 11)")
    p.add_argument("--cut-plot", metavar="FILE.png", help="plot of the --cut")
    p.add_argument("--reference", action="store_true",
                   help="every point through the per-point solver (slow; for checks)")
    p.add_argument("--no-resume", action="store_true",
                   help="ignore partial results next to --out and start afresh")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    _add_engine(p)
    p.set_defaults(func=cmd_map)

    p = sub.add_parser("robust", help="critical speed of an uncertain vehicle: distribution, "
                                      "failure probability, Sobol and local sensitivities")
    p.add_argument("--uncertainty", required=True, metavar="FILE",
                   help="uncertainty YAML (see config/uncertainty_tr08.yaml)")
    p.add_argument("--samples", type=_count("--samples", 2), default=1000, metavar="N",
                   help="Monte-Carlo samples (default 1000)")
    p.add_argument("--seed", type=_count("--seed", 0), default=0, metavar="S",
                   help="random seed (same seed, same numbers on any engine and chunking)")
    p.add_argument("--operating-speed", type=positive("--operating-speed"), default=None,
                   metavar="KMH", help="override the file's operating_speed_kmh")
    p.add_argument("--sobol-samples", type=_count("--sobol-samples", 8), default=None, metavar="B",
                   help="base size of the Sobol (Saltelli) design, a power of 2 (B (D+2) runs; "
                        "default about N / (4 (D+2)))")
    p.add_argument("--no-sobol", action="store_true", help="skip the Sobol indices")
    add_common(p)
    p.add_argument("--out", metavar="FILE", help="write the samples (.csv or .json)")
    p.add_argument("--plot", metavar="FILE.png", help="CDF of the critical speed by failure mode")
    p.add_argument("--sobol-plot", metavar="FILE.png", help="bar plot of the Sobol indices")
    p.add_argument("--tornado-plot", metavar="FILE.png", help="tornado plot of the elasticities")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    _add_engine(p)
    p.set_defaults(func=cmd_robust)


# ---------------------------------------------------------------------------
def _check_train_flags(args):
    """--cars conflicts (before any work): each car has its own C_L/C_theta."""
    if args.cars is None:
        if args.coupler is not None:
            raise CliError("--coupler: only with --cars (a train)")
        return
    for dim, flag in (("cl", "--cl"), ("cth", "--cth")):
        v = getattr(args, f"map_{dim}")
        if v is not None:
            what = "sweep" if v[0] == "swept" else "fix"
            raise CliError(f"maglev map: {flag} conflicts with --cars: each car of the train has its own "
                           f"C_L/C_theta (given in --cars), so a map cannot {what} {flag}; "
                           f"drop {flag} or --cars")
    if args.load_case:
        raise CliError("maglev map: --load-case conflicts with --cars: each car of the train has its own "
                       "C_L/C_theta (given in --cars); drop --load-case or --cars")


def _map_spec(args, params=None):
    """The MapSpec of the arguments; ``params`` (the vehicle) is needed with --cars."""
    from maglev_core.study.maps import MapSpec
    _check_train_flags(args)
    axes, fixed = [], {}
    for dim, flag in MAP_FLAGS:
        v = getattr(args, f"map_{dim}")
        if v is None:
            continue
        kind, val = v
        if dim == "delay_samples":
            vals = val if kind == "swept" else [val]
            if any(x != int(x) or x < 0 for x in vals):
                raise CliError(f"{flag}: whole numbers >= 0, got {vals}")
            val = [int(x) for x in vals] if kind == "swept" else int(val)
        if dim == "control_rate":
            vals = val if kind == "swept" else [val]
            if any(x <= 0 for x in vals):
                raise CliError(f"{flag}: rates must be positive (Hz), got {vals}")
        if kind == "swept":
            axes.append((dim, tuple(val)))
        else:
            fixed[dim] = val
    if not axes:
        raise CliError("maglev map: sweep one or two parameters, e.g. --kp 1000:2500:50 --kd 100:400:10")
    if len(axes) > 2:
        raise CliError(f"maglev map: at most two swept parameters, got {', '.join(a for a, _ in axes)}")
    size = 1
    for _, v in axes:
        size *= len(v)
    if args.load_case:
        size *= len(args.load_case)
    if size > 4_000_000:
        raise CliError(f"maglev map: {size} points is too many (max 4 000 000)")
    fg = tuple(tuple(g) for g in args.frame_gains) if args.frame_gains else None
    train = None
    if args.cars is not None:
        from maglev_bringup.cli import _train_of      # the parser of critical/sweep/locus/response
        train = _train_of(args, params)
    try:
        return MapSpec(tuple(axes), tuple(fixed.items()), fg,
                       tuple(args.load_case) if args.load_case else None,
                       args.operating_speed, args.max_speed, train)
    except ValueError as exc:
        raise CliError(f"maglev map: {exc}") from None


def cmd_map(args):
    from maglev_core.study.maps import compute_map
    _check_train_flags(args)
    params = vehicle_params(args) if args.cars is not None else None
    spec = _map_spec(args, params)
    if args.table and not (args.table.endswith(".csv") or args.table.endswith(".json")):
        raise CliError(f"--table {args.table}: expected a .csv or .json file name")
    for flag in ("plot", "cut_plot"):
        path = getattr(args, flag)
        if path and not path.endswith(".png"):
            raise CliError(f"--{flag.replace('_', '-')} {path}: expected a .png file name")
    if args.cut_plot and not args.cut:
        raise CliError("--cut-plot needs --cut DIM=VALUE")
    partial = _study_output(args)
    if params is None:
        params = vehicle_params(args)
    m = _compute(args, compute_map, params, spec, chunk_size=args.chunk_size, partial_dir=partial,
                 progress=args.progress, fast=not args.reference)
    _write_study(args, m)
    if args.cut_plot:
        try:
            c = m.cut(**dict(args.cut))
        except ValueError as exc:
            raise CliError(f"--cut: {exc}") from None
        save_plot(c.plot(), args.cut_plot)
    summary = _map_summary(m, args)
    if args.json:
        print(jsonio.dumps(summary, indent=1))
    else:
        print(f"map over {' x '.join(f'{d} ({n})' for d, n in zip(m.spec.dims, m.spec.shape))}: "
              f"{m.spec.size} points on {m.info['engine']}, {m.info['chunks']} chunks"
              + (f" ({m.info['resumed_chunks']} resumed)" if m.info["resumed_chunks"] else ""))
        if "train" in summary:
            t = summary["train"]
            print(f"  train of {t['n_cars']} car{'s' if t['n_cars'] > 1 else ''} (C_L/C_theta): "
                  + ", ".join(f"{c['cl']:g}/{c['cth']:g}" for c in t["cars"])
                  + f"; coupler {t['coupler_stiffness']:g} N/m, {t['coupler_damping']:g} N s/m")
        cs = summary["critical_speed_kmh"]
        if cs["min"] is not None:
            print(f"  critical speed {cs['min']:.1f} .. {cs['max']:.1f} km/h; best at "
                  + ", ".join(f"{k} = {v:g}" for k, v in summary["best_point"].items())
                  + ("" if "best_point_failure" not in summary else
                     " (fails at car {car}, frame {frame})".format(**summary["best_point_failure"])))
        print("  modes: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in summary["mode_counts"].items() if v))
        if args.operating_speed is not None:
            print(f"  safe at {args.operating_speed:g} km/h: {summary['safe_fraction'] * 100:.1f} % of the points")
        for what, path in (("map", args.out), ("table", args.table), ("plot", args.plot), ("cut plot", args.cut_plot)):
            if path:
                print(f"  {what}: {path}")
    return 0


def _map_summary(m, args):
    import numpy as np
    from maglev_core.modes import MODES
    from maglev_core.study.maps import train_summary
    v = m.critical_speed_kmh
    fin = np.isfinite(v)
    out = {"dims": list(m.spec.dims), "shape": list(m.spec.shape), "points": m.spec.size,
           "engine": m.info["engine"], "chunks": m.info["chunks"], "resumed_chunks": m.info["resumed_chunks"],
           "critical_speed_kmh": {"min": float(np.min(v[fin])) if fin.any() else None,
                                  "max": float(np.max(v[fin])) if fin.any() else None},
           "mode_counts": {k: int(np.sum(m.mode_code == i)) for i, k in enumerate(MODES)},
           "out": args.out}
    if m.spec.train is not None:
        out["train"] = train_summary(m.spec.train)
    if fin.any():
        vv = np.where(fin, v, -np.inf)
        ix = np.unravel_index(int(np.argmax(vv)), v.shape)
        best = {}
        for d, i in zip(m.spec.dims, ix):
            best[d] = float(m.coords()[d][i])
        out["best_point"] = best
        if m.car is not None and m.car[ix]:
            out["best_point_failure"] = {"car": int(m.car[ix]), "frame": int(m.frame[ix])}
    else:
        out["best_point"] = {}
    if args.operating_speed is not None:
        mg = m.margin_kmh
        out["safe_fraction"] = float(np.mean(mg > 0))
    return out


def cmd_robust(args):
    from dataclasses import replace

    from maglev_core.study.engine import MissingExtra
    from maglev_core.study.robust import UncertaintyError, robust_study
    from maglev_core.study.uncertainty import load_uncertainty
    params = vehicle_params(args)
    for flag in ("plot", "sobol_plot", "tornado_plot"):
        path = getattr(args, flag)
        if path and not path.endswith(".png"):
            raise CliError(f"--{flag.replace('_', '-')} {path}: expected a .png file name")
    if args.out and not (args.out.endswith(".csv") or args.out.endswith(".json")):
        raise CliError(f"--out {args.out}: expected a .csv or .json file name")
    if args.sobol_plot and args.no_sobol:
        raise CliError("--sobol-plot needs the Sobol indices (drop --no-sobol)")
    try:
        spec = load_uncertainty(args.uncertainty, params)
    except UncertaintyError as exc:
        raise CliError(f"maglev robust: {exc}") from None
    if args.operating_speed is not None:
        spec = replace(spec, operating_speed_kmh=args.operating_speed)
    partial = None
    if args.out:
        from maglev_core.study.maps import partial_dir_for
        partial = partial_dir_for(args.out)
    with _engine(args) as eng:
        try:
            r = robust_study(params, spec, args.samples, args.seed, engine=eng, chunk_size=args.chunk_size,
                             sobol_base=args.sobol_samples, sobol=not args.no_sobol,
                             progress=args.progress, partial_dir=partial)
        except MissingExtra as exc:
            raise CliError(f"maglev robust: {exc}") from None
        except ValueError as exc:
            raise CliError(f"maglev robust: {exc}") from None
    if args.out:
        write_rows(args.out, r.to_rows())
    if args.plot:
        save_plot(r.plot("cdf"), args.plot)
    if args.sobol_plot:
        save_plot(r.plot("sobol"), args.sobol_plot)
    if args.tornado_plot:
        save_plot(r.plot("tornado"), args.tornado_plot)
    d = r.to_dict()
    if args.json:
        print(jsonio.dumps(d, indent=1, default=_json_default))
        return 0
    cs = d["critical_speed_kmh"]
    nom = d["nominal"]
    print(f"{d['samples']} samples (seed {d['seed']}) of {spec.source} on {r.info['engine']}")
    ncs = nom.get("critical_speed_kmh")
    print(f"  nominal: {'stable' if ncs is None else format(ncs, '.1f') + ' km/h'} ({nom.get('mode')})")
    if cs["mean"] is not None:
        q = cs["quantiles"]
        fmt = lambda x: "-" if x is None else f"{x:.1f}"  # noqa: E731
        print(f"  critical speed: mean {cs['mean']:.1f} km/h, std {cs['std'] or 0:.1f}; "
              f"q5 {fmt(q['0.05'])}, median {fmt(q['0.5'])}, q95 {fmt(q['0.95'])}")
    print("  modes: " + ", ".join(f"{k.replace('_', ' ')} {v * 100:.1f} %" for k, v in d["mode_fractions"].items() if v))
    fp = d["failure_probability"]
    if fp:
        print(f"  P(failure below {spec.operating_speed_kmh:g} km/h):")
        for k, e in fp.items():
            print(f"    {k.replace('_', ' '):22s} {e['p']:.4f}  (95 % CI {e['ci95'][0]:.4f} .. {e['ci95'][1]:.4f})")
    if d["sobol"]:
        s = d["sobol"]
        order = sorted(range(len(s["names"])), key=lambda i: -s["ST"][i])
        print("  Sobol indices (S1 / ST): " + ", ".join(
            f"{s['names'][i]} {s['S1'][i]:.2f}/{s['ST'][i]:.2f}" for i in order[:6]))
    if d["elasticities"]:
        e = d["elasticities"]
        top = sorted((k for k in e if e[k] is not None), key=lambda k: -abs(e[k]))[:6]
        print("  elasticities d ln v*/d ln p: " + ", ".join(f"{k} {e[k]:+.2f}" for k in top))
    return 0


def _json_default(o):
    import numpy as np
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
