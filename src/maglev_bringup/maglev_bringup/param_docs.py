"""The shipped params files and the parameter reference, generated from the nodes' tables.

``python -m maglev_bringup.param_docs --write`` writes ``config/maglev_params.yaml``,
``config/controller_pd.yaml`` and ``docs/parameters.md`` from the tables
(:mod:`maglev_interfaces.parameters`); ``--check`` says which checked-in copy is stale
(exit 1), as ``tests/test_params_tables.py`` does. Nothing here is written by hand: to change
a default, a range or a description, change the node's table and run ``--write``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from maglev_controller.controller_params import COMPOSED, CONTROLLER
from maglev_monitor.live_view_params import LIVE_VIEW
from maglev_monitor.monitor_params import MONITOR
from maglev_log.nodes.recorder_params import RECORDER
from maglev_log.nodes.replay_params import REPLAY
from maglev_sim.aero_params import AERO
from maglev_sim.plant_params import PLANT
from maglev_bringup.scenario import RUNNER, SCENARIO_PARAMETERS

#: every node's table, in the order of the reference
TABLES = (PLANT, AERO, CONTROLLER, COMPOSED, MONITOR, LIVE_VIEW, RECORDER, REPLAY, RUNNER)

#: what ``ros2 launch maglev_bringup maglev.launch.py`` without a scenario runs: the launch
#: file's demo, a ramp through the 1 kHz critical speed of C_L = 0.6 (values, not defaults:
#: every parameter not named here keeps its table's default)
LAUNCH_DEMO = {
    "maglev_aero": {"profile": "ramp", "from_kmh": 380.0, "to_kmh": 520.0, "rate_kmh_per_s": 6.0,
                    "cl": 0.6},
}
#: the files generated, relative to the repository root
OUTPUTS = ("config/maglev_params.yaml", "config/controller_pd.yaml", "docs/parameters.md")


def _yaml_value(v) -> str:
    import json
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        r = repr(v)
        return r if ("e" in r or "." in r) else r + ".0"
    if isinstance(v, (int,)):
        return str(v)
    return json.dumps(v)          # strings and lists, quoted as YAML reads them


def _section(lines, node, table, values, skip=()):
    lines.append(f"/**/{node}:")
    lines.append("  ros__parameters:")
    for p in table:
        if p.name in skip:
            continue
        v = values.get(p.name, p.default)
        note = p.description + (f" ({p.unit})" if p.unit else "") + f"; {p.allowed}"
        if p.name in values:
            note = f"launch demo (default {_yaml_value(p.default)}); " + note
        lines.append(f"    {p.name}: {_yaml_value(v)}  # {note}")


def params_yaml() -> str:
    """``config/maglev_params.yaml``: the plant, aero and the monitor, for the launch file."""
    lines = ["# GENERATED from the nodes' parameter tables by `python -m maglev_bringup.param_docs --write`:",
             "# do not edit (change the table, e.g. src/maglev_sim/maglev_sim/plant_params.py).",
             "# ROS 2 parameters for `ros2 launch maglev_bringup maglev.launch.py` without a scenario;",
             "# node names are those the launch file gives. A scenario (`scenario:=FILE`) sets",
             "# its own values through the same tables.",
             "# The plant owns the loop's control rate, delay and vehicle file: the other nodes learn",
             "# them from its /maglev/loop declaration and have no such parameters."]
    for node, table in (("maglev_plant", PLANT), ("maglev_aero", AERO), ("maglev_monitor", MONITOR)):
        # an empty list has no type a params file can give it: left to the table's default
        _section(lines, node, table, LAUNCH_DEMO.get(node, {}),
                 skip=[p.name for p in table if p.type.endswith("_array") and not p.default])
    return "\n".join(lines) + "\n"


def controller_yaml() -> str:
    """``config/controller_pd.yaml``: the frame controllers' gains (Table 1's first set)."""
    lines = ["# GENERATED from maglev_controller/controller_params.py by",
             "# `python -m maglev_bringup.param_docs --write`: do not edit.",
             "# Gains of the per-frame controllers; the launch file sets `frame` per node."]
    _section(lines, "*", CONTROLLER, {}, skip=("frame",))
    lines[3] = "/**:"
    return "\n".join(lines) + "\n"


def _md_value(v) -> str:
    if isinstance(v, str):
        return f'`"{v}"`'
    if isinstance(v, list):
        return "`[" + ", ".join(f'"{x}"' if isinstance(x, str) else repr(x) for x in v) + "]`"
    return f"`{_yaml_value(v)}`"


def markdown() -> str:
    """``docs/parameters.md``: one table per node."""
    by_param = {}
    for key, (table, name) in SCENARIO_PARAMETERS.items():
        by_param.setdefault((table.node, name), []).append(key)
    out = ["# Node parameters", "",
           "<!-- GENERATED from the nodes' parameter tables by "
           "`python -m maglev_bringup.param_docs --write`: do not edit. -->", "",
           "Every node declares its parameters from one table in plain Python beside it "
           "(`maglev_sim/plant_params.py` and so on; the class is "
           "`maglev_interfaces.parameters.ParameterTable`): the descriptors that "
           "`ros2 param describe` shows, the ranges that `ros2 param set` enforces, the "
           "validation of a scenario (the *scenario key* column), the shipped params files "
           "and this page all come from it.", "",
           "**One owner for the loop's facts.** The control rate, the computation delay, the "
           "vehicle file and the model are the plant's (*owner*): it declares them, latched, on "
           "`/maglev/loop` (std_msgs/String, JSON), and the controllers, aero and the monitor "
           "learn them from there; none of them has such a parameter.", ""]
    for t in TABLES:
        out += [f"## `{t.node}`", "", t.summary[0].upper() + t.summary[1:] + ".", "",
                "| parameter | type | default | allowed | unit | set at run time | scenario key | description |",
                "|---|---|---|---|---|---|---|---|"]
        for p in t:
            keys = ", ".join(f"`{k}`" for k in by_param.get((t.node, p.name), [])) or ""
            desc = p.description + (" **(owner: declared on `/maglev/loop`)**" if p.owner else "")
            out.append(f"| `{p.name}` | {p.type} | {_md_value(p.default)} | {p.allowed.replace('|', '&#124;')} | "
                       f"{p.unit} | {'yes' if not p.read_only else 'no'} | {keys} | {desc} |")
        out.append("")
    return "\n".join(out)


def generated(root: Path) -> dict:
    """path -> the text it must hold."""
    return {root / "config/maglev_params.yaml": params_yaml(),
            root / "config/controller_pd.yaml": controller_yaml(),
            root / "docs/parameters.md": markdown()}


def stale(root: Path) -> list:
    """The generated files whose checked-in copy differs."""
    out = []
    for path, text in generated(root).items():
        try:
            if path.read_text() != text:
                out.append(path)
        except OSError:
            out.append(path)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m maglev_bringup.param_docs", description=__doc__.split("\n")[0])
    ap.add_argument("--root", type=Path, default=Path.cwd(), help="the repository root (default: .)")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", action="store_true", help="write the files")
    g.add_argument("--check", action="store_true", help="exit 1 if a checked-in copy is stale")
    args = ap.parse_args(argv)
    if args.write:
        for path, text in generated(args.root).items():
            path.write_text(text)
            print(f"wrote {path}")
        return 0
    bad = stale(args.root)
    for p in bad:
        print(f"stale: {p} (run python -m maglev_bringup.param_docs --write)", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
