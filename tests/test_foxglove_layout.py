"""The shipped Foxglove layout (config/foxglove/maglev_layout.json, issue 23 part 2) against
the topic contract: every message path it plots names a contract topic, a field of that topic's
type and an index inside the contract's names (16 magnets f1m1..f4m4 for the gaps and currents,
MONITOR_STATE_NAMES for the monitor's state, CAR_BODY_NAMES for the car body); the panels say
what they plot (frame j's magnets, the eigenvalues' real parts against the speed, the
verdict's level). The same paths are evaluated on messages decoded by Foxglove's readers from
a recorded log (tests/test_foxglove.py) and from the live view (tests/test_live_view_ros.py)."""
import importlib
import json
import re
from pathlib import Path

import pytest

from maglev_interfaces import contract

LAYOUT = Path(__file__).resolve().parents[1] / "config" / "foxglove" / "maglev_layout.json"
#: ``/topic.field[index]`` (Foxglove's message-path syntax, the subset the layout uses)
PATH = re.compile(r"^(?P<topic>/[A-Za-z0-9_/]+)\.(?P<field>[a-z_]+)\[(?P<index>\d+)\]$")


def load_layout() -> dict:
    return json.loads(LAYOUT.read_text())


def layout_paths(layout) -> list:
    """Every message path of the layout's panels: (panel id, role, path)."""
    out = []
    for pid, cfg in layout["configById"].items():
        for s in cfg.get("paths", []):
            out.append((pid, "series", s["value"]))
        if "xAxisPath" in cfg:
            out.append((pid, "x", cfg["xAxisPath"]["value"]))
        if pid.startswith("Indicator!"):
            out.append((pid, "indicator", cfg["path"]))
    return out


def parse_path(path: str) -> tuple:
    m = PATH.match(path)
    assert m, f"not a /topic.field[index] path: {path!r}"
    return m["topic"], m["field"], int(m["index"])


def evaluate(path: str, decoded: dict):
    """The value a message path takes on a decoded message (a dict of fields, as Foxglove's
    reader gives it, made plain JSON): a number, or None for a NaN."""
    _, field, index = parse_path(path)
    values = decoded[field]
    assert index < len(values), (path, len(values))
    return values[index]


def _names(topic: str) -> list:
    return {contract.GAPS: contract.magnet_names(), contract.CURRENTS: contract.magnet_names(),
            contract.MONITOR_STATE: list(contract.MONITOR_STATE_NAMES),
            contract.CAR_BODY: list(contract.CAR_BODY_NAMES)}[topic]


def _message_fields(type_name: str) -> dict:
    pkg, _, name = type_name.split("/")
    cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
    return cls.get_fields_and_field_types()


def test_every_path_is_a_contract_topic_field_and_name():
    layout = load_layout()
    paths = layout_paths(layout)
    assert len(paths) > 40
    topics = contract.all_topics()
    for pid, role, path in paths:
        topic, field, index = parse_path(path)
        assert topic in topics, (pid, path)
        fields = _message_fields(topics[topic])
        assert fields.get(field) == "sequence<double>", (pid, path, fields.get(field))
        assert index < len(_names(topic)), (pid, path)


def test_the_panels_plot_what_they_say():
    layout = load_layout()
    cfg = layout["configById"]
    mags = contract.magnet_names()
    for j in range(1, contract.N_FRAMES + 1):
        for pid, topic, field in ((f"Plot!gapsf{j}", contract.GAPS, "position"),
                                  (f"Plot!currentsf{j}", contract.CURRENTS, "effort")):
            series = cfg[pid]["paths"]
            assert [s["label"] for s in series] == contract.frame_magnet_names(j), pid
            for s in series:
                t, f, i = parse_path(s["value"])
                assert (t, f, mags[i]) == (topic, field, s["label"]), (pid, s)
                assert s["timestampMethod"] == "headerStamp"      # sim time, live and in a log
    names = contract.MONITOR_STATE_NAMES
    eig = cfg["Plot!eigenvalues"]
    assert eig["xAxisVal"] == "custom"
    assert names[parse_path(eig["xAxisPath"]["value"])[2]] == "speed_kmh"
    assert [names[parse_path(s["value"])[2]] for s in eig["paths"]] == ["re_1", "re_2", "re_3", "re_4"]
    margin = [names[parse_path(s["value"])[2]] for s in cfg["Plot!margin"]["paths"]]
    assert "margin_kmh" in margin
    assert names[parse_path(cfg["Indicator!verdict"]["path"])[2]] == "level"
    body = [parse_path(s["value"]) for s in cfg["Plot!carbody"]["paths"]]
    assert body == [(contract.CAR_BODY, "effort", 0), (contract.CAR_BODY, "effort", 1)]
    # the diagnostics panels show the monitor's status by its name
    from maglev_monitor.monitor_node import STATUS_NAME
    st = cfg["DiagnosticStatusPanel!monitor"]
    assert (st["topicToRender"], st["selectedName"], st["selectedHardwareId"]) == (
        contract.DIAGNOSTICS, STATUS_NAME, "maglev_monitor")


def _panel_ids(node) -> set:
    if isinstance(node, str):
        return {node}
    return _panel_ids(node["first"]) | _panel_ids(node["second"])


def test_the_layout_tree_shows_every_configured_panel():
    layout = load_layout()
    assert _panel_ids(layout["layout"]) == set(layout["configById"])


@pytest.mark.parametrize("bad", ["/maglev/gaps.position", "maglev/gaps.position[0]", "/maglev/gaps.position[x]"])
def test_a_path_outside_the_subset_is_refused(bad):
    with pytest.raises(AssertionError):
        parse_path(bad)
