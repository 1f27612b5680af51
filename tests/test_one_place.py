"""One place for each fact (issue 14): a second definition creeping back fails here.

Parsed, not imported: string and number constants in the sources of src/.
"""
import ast
from pathlib import Path


from maglev_core.modes import MODES

SRC = Path(__file__).resolve().parent.parent / "src"


def _sources():
    return [f for f in SRC.rglob("*.py") if "/test/" not in str(f) and "/build/" not in str(f)]


def _constants(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    doc_nodes = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)):
            body = getattr(node, "body", [])
            if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant):
                doc_nodes.add(id(body[0].value))
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and id(node) not in doc_nodes:
            yield node.value, node.lineno


def _mode_uses(path):
    """Mode names used as values: every ``dynamic_instability``, ``static_instability`` and
    ``magnet_lock`` constant, and ``stable`` where a mode is compared with it (elsewhere it is
    a word of a message or a field name)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    as_value = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            as_value.update(id(n) for n in [node.left, *node.comparators])
            for n in [node.left, *node.comparators]:
                if isinstance(n, (ast.Tuple, ast.List, ast.Set)):
                    as_value.update(id(e) for e in n.elts)
    for value, line, node_id in _constant_nodes(tree):
        if isinstance(value, str) and value in MODES and (value != "stable" or node_id in as_value):
            yield value, line


def _constant_nodes(tree):
    doc = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) \
                and isinstance(body[0].value, ast.Constant):
            doc.add(id(body[0].value))
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and id(node) not in doc:
            yield node.value, node.lineno, id(node)


def test_failure_mode_names_are_defined_once():
    """The failure-mode names are spelt only in maglev_core/modes.py; everything else
    imports them from there."""
    home = SRC / "maglev_core" / "maglev_core" / "modes.py"
    bad = [f"{f.relative_to(SRC)}:{line}: {value!r}" for f in _sources() if f != home
           for value, line in _mode_uses(f)]
    assert not bad, "use maglev_core.modes instead of spelling a mode:\n" + "\n".join(bad)


def _names(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            yield node.id, node.lineno
        elif isinstance(node, ast.Attribute):
            yield node.attr, node.lineno
        elif isinstance(node, ast.alias):
            yield node.name.split(".")[-1], getattr(node, "lineno", 0)


def test_qos_is_defined_once():
    """The topics' QoS lives in contract.OFFERED_QOS / LOCKSTEP_READER_QOS; only
    maglev_interfaces/qos.py turns it into rclpy policies."""
    home = SRC / "maglev_interfaces" / "maglev_interfaces" / "qos.py"
    policies = {"ReliabilityPolicy", "DurabilityPolicy", "QoSProfile", "HistoryPolicy"}
    bad = [f"{f.relative_to(SRC)}:{line}: {name}" for f in _sources() if f != home
           for name, line in _names(f) if name in policies]
    # and no second table of (reliability, durability, ...) outside the contract
    contract = SRC / "maglev_interfaces" / "maglev_interfaces" / "contract.py"
    for f in _sources():
        if f in (contract, home):
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Tuple) and len(node.elts) >= 2 and all(
                    isinstance(e, ast.Constant) for e in node.elts[:2]) and \
                    node.elts[0].value in ("reliable", "best_effort") and \
                    node.elts[1].value in ("volatile", "transient_local"):
                bad.append(f"{f.relative_to(SRC)}:{node.lineno}: a QoS tuple")
    assert not bad, "take QoS from maglev_interfaces (contract, qos):\n" + "\n".join(bad)


#: the parameter tables and the files that hold them (each default and range is written there)
TABLE_FILES = {"maglev_sim/maglev_sim/plant_params.py", "maglev_sim/maglev_sim/aero_params.py",
               "maglev_controller/maglev_controller/controller_params.py",
               "maglev_monitor/maglev_monitor/monitor_params.py",
               "maglev_monitor/maglev_monitor/live_view_params.py",
               "maglev_log/maglev_log/nodes/recorder_params.py",
               "maglev_log/maglev_log/nodes/replay_params.py"}


#: files that hold chosen values, not defaults: the launch file's demo (param_docs.LAUNCH_DEMO)
VALUES_NOT_DEFAULTS = {"maglev_bringup/maglev_bringup/param_docs.py"}


def _tables():
    from maglev_bringup.scenario import RUNNER
    from maglev_controller.controller_params import COMPOSED, CONTROLLER
    from maglev_monitor.live_view_params import LIVE_VIEW
    from maglev_monitor.monitor_params import MONITOR
    from maglev_log.nodes.recorder_params import RECORDER
    from maglev_log.nodes.replay_params import REPLAY
    from maglev_sim.aero_params import AERO
    from maglev_sim.plant_params import PLANT
    return [PLANT, AERO, CONTROLLER, COMPOSED, MONITOR, LIVE_VIEW, RECORDER, REPLAY, RUNNER]


def _number(node) -> bool:
    """A literal number other than 0 (zero reads "none": no delay, no integral gain)."""
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        node = node.operand
    return isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
        and not isinstance(node.value, bool) and node.value != 0


def _names_by_package() -> dict:
    """Which parameter names a package must not write numbers for: its own nodes' tables, and
    the plant's run-wide facts (owner) everywhere; the bringup maps every table."""
    from maglev_controller.controller_params import COMPOSED, CONTROLLER
    from maglev_monitor.live_view_params import LIVE_VIEW
    from maglev_monitor.monitor_params import MONITOR
    from maglev_log.nodes.recorder_params import RECORDER
    from maglev_log.nodes.replay_params import REPLAY
    from maglev_sim.aero_params import AERO
    from maglev_sim.plant_params import PLANT
    owner = {p.name for p in PLANT if p.owner}
    own = {"maglev_sim": [PLANT, AERO], "maglev_controller": [CONTROLLER, COMPOSED],
           "maglev_monitor": [MONITOR, LIVE_VIEW, RECORDER, REPLAY], "maglev_interfaces": [],
           "maglev_bringup": _tables()}
    return {pkg: owner | {p.name for t in ts for p in t} for pkg, ts in own.items()}


def test_node_parameters_are_written_only_in_their_tables():
    """A node parameter's default or range is written once, in its node's table: no file of the
    node packages or the bringup writes a number beside a table parameter's name (a dict entry
    ``"kp": 1800.0``, a call ``declare(node, "kp", 1800.0)``, a keyword ``kp=1800.0`` or a
    function default), and no node declares a parameter but through its table."""
    by_pkg = _names_by_package()
    assert {"control_rate_hz", "kp", "kd", "delay_samples", "update_rate_hz"} <= by_pkg["maglev_bringup"]
    assert "control_rate_hz" in by_pkg["maglev_monitor"] and "kp" in by_pkg["maglev_controller"]
    bad = []
    for f in _sources():
        rel = str(f.relative_to(SRC))
        if rel in TABLE_FILES or rel in VALUES_NOT_DEFAULTS or rel.startswith(("maglev_core/", "maglev_log/")):
            continue
        names = by_pkg[rel.split("/")[0]]
        for node in ast.walk(ast.parse(f.read_text())):
            where = f"{rel}:{getattr(node, 'lineno', 0)}"
            if isinstance(node, ast.Dict):
                for k, v in zip(node.keys, node.values):
                    if isinstance(k, ast.Constant) and k.value in names and _number(v):
                        bad.append(f"{where}: {k.value!r}: {ast.unparse(v)}")
            elif isinstance(node, ast.Call):
                if (len(node.args) >= 2 and isinstance(node.args[0], ast.Constant)
                        and node.args[0].value in names and _number(node.args[1])):
                    bad.append(f"{where}: {ast.unparse(node)[:60]}")
                if len(node.args) >= 3 and isinstance(node.args[1], ast.Constant) \
                        and node.args[1].value in names and _number(node.args[2]):
                    bad.append(f"{where}: {ast.unparse(node)[:60]}")
                for kw in node.keywords:
                    if kw.arg in names and _number(kw.value):
                        bad.append(f"{where}: {kw.arg}={ast.unparse(kw.value)}")
                if isinstance(node.func, ast.Attribute) and node.func.attr == "declare_parameter" \
                        and rel != "maglev_interfaces/maglev_interfaces/ros_node.py":
                    bad.append(f"{where}: declare_parameter outside declare_table")
            elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                args = node.args.args[-len(node.args.defaults):] if node.args.defaults else []
                for a, d in list(zip(args, node.args.defaults)) + list(zip(node.args.kwonlyargs,
                                                                           node.args.kw_defaults)):
                    if d is not None and a.arg in names and _number(d):
                        bad.append(f"{where}: def {node.name}({a.arg}={ast.unparse(d)})")
    assert not bad, "write these in the node's parameter table:\n" + "\n".join(bad)


def test_every_table_default_is_in_its_range():
    """The tables check their own defaults (a Param validates its default when it is made), and
    every node's table is reachable: the shipped params files are generated from them."""
    for t in _tables():
        for p in t:
            assert p.check(p.default) == p.default or p.type.endswith("_array")


def test_stop_tolerance_is_defined_once():
    """2e-4 m, the gap within which a magnet is at the stop, is plant.STOP_TOLERANCE_M."""
    home = SRC / "maglev_core" / "maglev_core" / "model" / "plant.py"
    bad = [f"{f.relative_to(SRC)}:{line}" for f in _sources() if f != home
           for value, line in _constants(f) if isinstance(value, float) and value == 2e-4]
    assert not bad, "use maglev_core.model.plant.STOP_TOLERANCE_M: " + ", ".join(bad)
