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
    maglev_interfaces/ros_io.py turns it into rclpy policies."""
    home = SRC / "maglev_interfaces" / "maglev_interfaces" / "ros_io.py"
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
    assert not bad, "take QoS from maglev_interfaces (contract, ros_io):\n" + "\n".join(bad)


def test_run_defaults_are_defined_once():
    """The plant node's parameter defaults for the run options are the scenario's
    (maglev_core.scenario.RUN_DEFAULTS), not literals of their own."""
    from maglev_core.scenario import RUN_DEFAULTS
    node = SRC / "maglev_sim" / "maglev_sim" / "plant_node.py"
    bad = []
    for call in ast.walk(ast.parse(node.read_text())):
        if (isinstance(call, ast.Call) and getattr(call.func, "id", None) == "D" and len(call.args) >= 2
                and isinstance(call.args[0], ast.Constant) and call.args[0].value in RUN_DEFAULTS
                and isinstance(call.args[1], ast.Constant)):
            bad.append(f"{call.args[0].value} = {call.args[1].value!r} (line {call.lineno})")
    assert not bad, "plant_node: use RUN_DEFAULTS for " + ", ".join(bad)


def test_stop_tolerance_is_defined_once():
    """2e-4 m, the gap within which a magnet is at the stop, is plant.STOP_TOLERANCE_M."""
    home = SRC / "maglev_core" / "maglev_core" / "model" / "plant.py"
    bad = [f"{f.relative_to(SRC)}:{line}" for f in _sources() if f != home
           for value, line in _constants(f) if isinstance(value, float) and value == 2e-4]
    assert not bad, "use maglev_core.model.plant.STOP_TOLERANCE_M: " + ", ".join(bad)
