"""The package layout's dependency arrows (README, "Architecture"): who may import whom.

Each package's sources are parsed (not imported) and every ``import``/``from`` is checked
against the allowed set below. The core and the log stack must import no ROS at all, so
that a plain ``pip install`` of them works where no ROS exists (a Dask worker, a notebook).
"""
import ast
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src"

#: package -> workspace packages it may import (arrows point down only)
ALLOWED = {
    "maglev_core": set(),
    "maglev_interfaces": {"maglev_core"},
    "maglev_log": {"maglev_core", "maglev_interfaces"},     # rclpy only in maglev_log.nodes
    "maglev_sim": {"maglev_core", "maglev_interfaces"},
    "maglev_controller": {"maglev_core", "maglev_interfaces"},
    "maglev_monitor": {"maglev_core", "maglev_interfaces", "maglev_log"},
    "maglev_bringup": {"maglev_core", "maglev_interfaces", "maglev_log", "maglev_sim",
                       "maglev_controller", "maglev_monitor"},
}
WORKSPACE = set(ALLOWED)
#: third-party modules that mean "ROS": forbidden in the no-ROS layers
ROS_MODULES = {"rclpy", "rosidl_runtime_py", "std_msgs", "sensor_msgs", "geometry_msgs",
               "diagnostic_msgs", "rosgraph_msgs", "rcl_interfaces", "launch", "launch_ros",
               "builtin_interfaces", "rosbag2_py"}
#: modules of maglev_interfaces that import rclpy (the transport); the rest is pure
ROS_FREE_MODULES = {"maglev_interfaces/contract.py", "maglev_interfaces/cdr.py",
                    "maglev_interfaces/parameters.py", "maglev_interfaces/handover.py"}
#: the nodes' parameter tables: plain Python (the scenario, the docs and the CLI read them
#: without a ROS environment)
TABLE_MODULES = ["maglev_sim/maglev_sim/plant_params.py", "maglev_sim/maglev_sim/aero_params.py",
                 "maglev_controller/maglev_controller/controller_params.py",
                 "maglev_monitor/maglev_monitor/monitor_params.py",
                 "maglev_monitor/maglev_monitor/live_view_params.py",
                 "maglev_log/maglev_log/nodes/recorder_params.py",
                 "maglev_log/maglev_log/nodes/replay_params.py"]


def _imports(path: Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name.split(".")[0], node.lineno
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module.split(".")[0], node.lineno


def _sources(pkg):
    return sorted((SRC / pkg / pkg).rglob("*.py")) + sorted((SRC / pkg / "launch").glob("*.py"))


@pytest.mark.parametrize("pkg", sorted(ALLOWED))
def test_arrows_point_down(pkg):
    bad = []
    for f in _sources(pkg):
        for mod, line in _imports(f):
            if mod in WORKSPACE and mod != pkg and mod not in ALLOWED[pkg]:
                # the maglev_sim launch alias includes maglev_bringup's file by path, never by import
                bad.append(f"{f.relative_to(SRC)}:{line} imports {mod}")
    assert not bad, f"{pkg} may import only {sorted(ALLOWED[pkg])}:\n" + "\n".join(bad)


#: the log's ROS nodes, beside its format: the only rclpy code of maglev_log
LOG_NODES = SRC / "maglev_log" / "maglev_log" / "nodes"


@pytest.mark.parametrize("pkg", ["maglev_core", "maglev_log"])
def test_no_ros_in_the_libraries(pkg):
    """The core and the log format import no ROS (the log's nodes, maglev_log.nodes, apart)."""
    bad = [f"{f.relative_to(SRC)}:{line} imports {mod}" for f in _sources(pkg)
           if LOG_NODES not in f.parents
           for mod, line in _imports(f) if mod in ROS_MODULES]
    assert not bad, "\n".join(bad)


def test_the_log_format_does_not_import_its_nodes():
    bad = [f"{f.relative_to(SRC)}:{n.lineno}" for f in _sources("maglev_log") if LOG_NODES not in f.parents
           for n in ast.walk(ast.parse(f.read_text()))
           if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("maglev_log.nodes")]
    assert not bad, bad


def test_pure_parts_of_the_interfaces():
    for rel in ROS_FREE_MODULES:
        f = SRC / "maglev_interfaces" / rel
        assert not {m for m, _ in _imports(f)} & ROS_MODULES, f


@pytest.mark.parametrize("rel", TABLE_MODULES)
def test_parameter_tables_are_plain_python(rel):
    f = SRC / rel
    mods = {m for m, _ in _imports(f)}
    assert not mods & ROS_MODULES, f
    # the interfaces' parameter class; the controllers' table reads the law names of laws.py
    assert mods <= {"maglev_interfaces", "maglev_controller", "__future__"}, f"{rel} imports {sorted(mods)}"


def test_every_package_is_listed():
    assert {p.name for p in SRC.iterdir() if (p / "package.xml").is_file()} == WORKSPACE


def test_core_imports_without_ros(tmp_path):
    """The core imports in an interpreter that cannot see any ROS package."""
    import subprocess
    code = ("import sys, importlib.abc\n"
            "class Block(importlib.abc.MetaPathFinder):\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            f"        if name.split('.')[0] in {sorted(ROS_MODULES | {'ament_index_python'})!r}:\n"
            "            raise ImportError('no ROS here: ' + name)\n"
            "sys.meta_path.insert(0, Block())\n"
            f"sys.path.insert(0, {str(SRC / 'maglev_core')!r})\n"
            "import maglev_core as c\n"
            "p = c.load_vehicle_params()\n"
            "print(round(c.critical_speed(p, 0.6, 0.0, c.Gains(1800, 200)).critical_speed_kmh, 1))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={"PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "518.9"    # Table 1, C_L 0.6 up, kp 1800 kd 200


# --------------------------------------------------------------------------
# the rooms of the core
# --------------------------------------------------------------------------
CORE = SRC / "maglev_core" / "maglev_core"
#: room of the core -> the rooms it may import (module level or inside a function). The
#: one-file rooms at the bottom (errors, modes, blas, speed) import almost nothing; a result's
#: ``.plot()`` imports its figure from plot/ (python-control's habit), and plot/ imports no
#: analysis back.
CORE_ROOMS = {
    "errors": set(), "modes": set(), "blas": set(), "files": set(), "jsonio": set(),
    "speed": {"errors"},
    "faults": {"errors"},                   # a run's faults: what the plant, laws and monitor read
    "model": {"errors", "files", "ride"},   # model.plant: the guideway signal under each magnet
    "laws": {"model"},                      # the frame laws the controller nodes run
    # analysis.records: ride indices of a log; analysis.event: the frame laws close the
    # nonlinear plant as the controller nodes do
    "analysis": {"model", "modes", "errors", "jsonio", "plot", "ride", "laws"},
    "ride": {"model", "analysis", "plot", "blas", "errors", "files"},
    "study": {"analysis", "model", "modes", "blas", "errors", "files", "plot"},
    "plot": {"modes", "model"},
    "__init__": {"model", "analysis", "modes"},
}
#: the few arrows between rooms that are allowed for one module only
CORE_MODULE_EXCEPTIONS = {("model", "ride"): {"model/plant.py": {"ride.guideway"}},
                          ("analysis", "ride"): {"analysis/records.py": {"ride.indices"}}}


def _core_imports():
    """(module path relative to the core, imported core module 'room.mod' or 'room', line)."""
    for f in sorted(CORE.rglob("*.py")):
        rel = f.relative_to(CORE).as_posix()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                    and node.module.startswith("maglev_core"):
                parts = node.module.split(".")[1:]
                if parts:
                    yield rel, ".".join(parts), node.lineno
                else:
                    for a in node.names:
                        yield rel, a.name, node.lineno
            elif isinstance(node, ast.ImportFrom) and node.level > 0:
                yield rel, "<relative>", node.lineno
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("maglev_core."):
                        yield rel, ".".join(a.name.split(".")[1:]), node.lineno


def _room(rel: str) -> str:
    return rel.split("/")[0] if "/" in rel else rel[:-3]


def test_core_rooms_import_only_downwards():
    bad = []
    for rel, mod, line in _core_imports():
        if mod == "<relative>":
            bad.append(f"{rel}:{line}: a relative import (name the room)")
            continue
        src, dst = _room(rel), mod.split(".")[0]
        if src == dst:
            continue
        if dst not in CORE_ROOMS.get(src, set()):
            bad.append(f"{rel}:{line}: {src} may not import {dst} ({mod})")
            continue
        only = CORE_MODULE_EXCEPTIONS.get((src, dst))
        if only is not None and not (rel in only and mod in only[rel]):
            bad.append(f"{rel}:{line}: {src} -> {dst} is allowed only for {sorted(only)}")
    assert not bad, "\n".join(bad)


def test_core_modules_import_no_circle():
    """No two modules of the core import each other, directly or round a loop (imports inside
    functions count too)."""
    files = {f.relative_to(CORE).as_posix() for f in CORE.rglob("*.py")}

    def target(mod):
        p = mod.replace(".", "/")
        for cand in (p + ".py", p + "/__init__.py"):
            if cand in files:
                return cand
        return None
    graph = {f: set() for f in files}
    for rel, mod, _ in _core_imports():
        t = target(mod) if mod != "<relative>" else None
        if t and t != rel and not t.endswith("__init__.py"):
            graph[rel].add(t)
    # Tarjan-free check: depth-first search for a back edge
    state, stack, cycles = {}, [], []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in graph[n]:
            if state.get(m) == 1:
                cycles.append(stack[stack.index(m):] + [m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2
    for n in sorted(graph):
        if n not in state:
            visit(n)
    assert not cycles, "import circles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_every_core_room_is_listed():
    rooms = {_room(f.relative_to(CORE).as_posix()) for f in CORE.rglob("*.py")}
    assert rooms <= set(CORE_ROOMS), sorted(rooms - set(CORE_ROOMS))
