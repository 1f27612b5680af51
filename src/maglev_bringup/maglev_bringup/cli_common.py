"""What the ``maglev`` subcommands share: the parser, the user error, argument types, the
common options and the writers of tables and plots.

:mod:`maglev_bringup.cli` and the modules that add subcommands to it
(:data:`maglev_bringup.cli.EXTENSIONS`) all take these from here.
"""
from __future__ import annotations

import argparse
import csv
import math

from maglev_core import jsonio
from maglev_core.errors import MaglevError
from maglev_controller.controller_params import CONTROLLER
from maglev_sim.plant_params import PLANT

#: exit status of a usage or input error (``MaglevError.exit_code``)
EXIT_USAGE = MaglevError.exit_code
#: exit status of an unexpected error (a bug)
EXIT_ERROR = 1


class CliError(MaglevError):
    """A user error of the command line: its message is printed bare, as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors raise :class:`CliError` (one line, no usage dump)."""

    def error(self, message):
        """Raise :class:`CliError` with ``PROG: MESSAGE``."""
        raise CliError(f"{self.prog}: {message}")


# -- argument types ------------------------------------------------------------
def number(name):
    """Return an argparse type for option ``name`` that parses a finite number."""
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} expects a number, got {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} expects a finite number, got {text!r}")
        return v
    return parse


def positive(name):
    """Return an argparse type for option ``name`` that parses a finite number > 0."""
    base = number(name)

    def parse(text):
        v = base(text)
        if v <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be positive, got {text!r}")
        return v
    return parse


def number_range(name):
    """Return an argparse type for ``name``: ``start:stop:step`` (inclusive) or a comma list -> list."""
    def parse(text):
        try:
            if ":" in text:
                parts = [float(p) for p in text.split(":")]
                if len(parts) != 3:
                    raise ValueError
                start, stop, step = parts
                if step <= 0 or stop < start:
                    raise argparse.ArgumentTypeError(
                        f"{name}: need start <= stop and step > 0 in start:stop:step, got {text!r}")
                n = int(math.floor((stop - start) / step + 1e-9)) + 1
                if n > 100000:
                    raise argparse.ArgumentTypeError(f"{name}: {n} points is too many (max 100000)")
                return [start + i * step for i in range(n)]
            vals = [float(p) for p in text.split(",") if p.strip()]
            if not vals:
                raise ValueError
            return vals
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name} expects start:stop:step or a comma-separated list, got {text!r}") from None
    return parse


def plant_parameter(flag, name):
    """Parse a flag that sets one of the plant's parameters (``--control-rate``,
    ``--delay-samples``) by that parameter's table: the same type and range as a run and a
    scenario accept, named by the flag."""
    param = PLANT[name]

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} expects a number, got {text!r}") from None
        v, why = param.problem(int(v) if param.type == "integer" and v.is_integer() else v)
        if why:
            raise argparse.ArgumentTypeError(f"{flag}: {why}")
        return v
    return parse


def delay_samples(text):
    """Parse ``--delay-samples``: a whole number of control periods, in the plant's range."""
    return plant_parameter("--delay-samples", "delay_samples")(text)


def control_rate(text):
    """Parse ``--control-rate``: Hz, in the plant's range."""
    return plant_parameter("--control-rate", "control_rate_hz")(text)


def check_plant_values(flag, name, values):
    """Raise :class:`CliError` for the first of ``values`` (``--values`` of a sweep) outside the
    plant parameter's range."""
    param = PLANT[name]
    for v in values:
        _, why = param.problem(int(v) if param.type == "integer" and float(v).is_integer() else v)
        if why:
            raise CliError(f"{flag}: {param.name}: {why}")


def frame_gains(text):
    """Parse ``--frame-gains``: ``KP/KD[/KI]`` of frames 1 to 4, comma separated -> 4 (kp, kd, ki)."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 4:
        raise argparse.ArgumentTypeError(
            f"--frame-gains expects 4 comma-separated KP/KD[/KI] (frames 1 to 4), got {text!r}")
    out = []
    for j, part in enumerate(parts, start=1):
        fields = part.split("/")
        try:
            vals = [float(f) for f in fields]
        except ValueError:
            vals = None
        if vals is None or len(vals) not in (2, 3) or not all(math.isfinite(v) for v in vals):
            raise argparse.ArgumentTypeError(
                f"--frame-gains: frame {j}: expected KP/KD or KP/KD/KI (numbers), got {part!r}")
        out.append(tuple(vals) if len(vals) == 3 else (vals[0], vals[1], 0.0))
    return out


# -- common options --------------------------------------------------------------
def add_load_and_gains(p, kp=CONTROLLER.default("kp"), kd=CONTROLLER.default("kd")):
    """Add the load, gain, control-rate and delay options (--cl ... --frame-gains) to ``p``; the
    gains default to the frame controllers' (their parameter table)."""
    p.add_argument("--cl", type=number("--cl"), default=0.0,
                   help="lift coefficient C_L (positive upward, negative downward)")
    p.add_argument("--cth", type=number("--cth"), default=0.0,
                   help="pitching-moment coefficient C_theta")
    p.add_argument("--kp", type=number("--kp"), default=kp, help="position gain k_p, V/m")
    p.add_argument("--kd", type=number("--kd"), default=kd, help="velocity gain k_d, V s/m")
    p.add_argument("--ki", type=number("--ki"), default=0.0,
                   help="integral gain k_i, V/(m s) (0: PD, the paper's loop)")
    p.add_argument("--control-rate", type=control_rate, default=None, metavar="HZ",
                   help="sampled control at this rate (zero-order hold); default continuous")
    p.add_argument("--delay-samples", type=delay_samples, default=0, metavar="D",
                   help="computation delay in control periods (needs --control-rate): the voltage "
                        "held over [t_k, t_k+T) is computed from the gaps of t_(k-D); default 0")
    p.add_argument("--frame-gains", type=frame_gains, default=None,
                   metavar="KP/KD[/KI],KP/KD[/KI],KP/KD[/KI],KP/KD[/KI]",
                   help="gains of frames 1 to 4 (override --kp/--kd/--ki)")


def add_common(p):
    """Add the vehicle parameter file option (--params) to ``p``."""
    p.add_argument("--params", default=None, metavar="FILE",
                   help="vehicle parameter file (default: config/vehicle_tr08.yaml)")


def add_outputs(p, out_help: str, plot_help: str):
    """Add --json, --out FILE (.csv or .json) and --plot FILE.png to ``p``."""
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--out", metavar="FILE", help=out_help)
    p.add_argument("--plot", metavar="FILE.png", help=plot_help)


# -- from the parsed arguments -------------------------------------------------------
def vehicle_params(args):
    """Return the ``VehicleParams`` of ``--params`` (the default vehicle when unset)."""
    from maglev_core.model.params import load_vehicle_params
    return load_vehicle_params(args.params)


def gains_from_args(args):
    """Return the loop's gains: uniform ``Gains`` from --kp/--kd/--ki, or per frame from --frame-gains."""
    from maglev_core.model import Gains
    fg = getattr(args, "frame_gains", None)
    if fg:
        from maglev_core.model import LoopGains
        return LoopGains.per_frame([Gains(*g) for g in fg])
    return Gains(args.kp, args.kd, args.ki)


def check_delay(args):
    """Raise :class:`CliError` when --delay-samples is given without --control-rate."""
    if getattr(args, "delay_samples", 0) and not getattr(args, "control_rate", None):
        raise CliError(f"maglev {args.command}: --delay-samples needs --control-rate "
                       "(a computation delay is a whole number of control periods)")


# -- outputs -----------------------------------------------------------------------
def write_rows(path, rows):
    """Write ``rows`` (a list of dicts) to ``path``, .csv or .json (else :class:`CliError`)."""
    if path.endswith(".json"):
        with open(path, "w") as f:
            f.write(jsonio.dumps(rows, indent=1))
    elif path.endswith(".csv"):
        with open(path, "w", newline="") as f:
            if rows:
                w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
                w.writeheader()
                w.writerows(rows)
    else:
        raise CliError(f"--out {path}: expected a .csv or .json file name")


def save_plot(ax, path):
    """Save the figure of ``ax`` to ``path``, a .png (else :class:`CliError`)."""
    if not path.endswith(".png"):
        raise CliError(f"--plot {path}: expected a .png file name")
    from maglev_core.plot.figures import save
    save(ax, path)
