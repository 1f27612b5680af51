"""The handover rule (maglev_interfaces.handover, no ROS): a declared window covers [from, until)
of sim time while ACTIVE; a frame's step takes its voltages only when exactly one declaration
covers it; a declaration that cannot be read is refused naming the field; the scenario's and
the launch file's way of leaving a frame to your own controller."""
import json

import pytest

from maglev_interfaces.handover import (Declaration, DeclarationError, Roster, parse_declaration,
                                        window_fields)

S = 1_000_000_000


def _decl(node, t0=0.0, t1=None, state="active"):
    return parse_declaration(json.dumps({"node": node, "kp": 1800.0, "kd": 200.0,
                                         **window_fields(t0, t1, state == "active")}))


def test_a_window_covers_from_its_start_to_before_its_end():
    d = _decl("/a", 3.0, 5.0)
    assert [d.covers(t) for t in (3 * S - 1, 3 * S, 5 * S - 1, 5 * S)] == [False, True, True, False]
    assert _decl("/a").covers(10**15)                       # no end
    assert not _decl("/a", state="inactive").covers(S)      # not ACTIVE: nothing


def test_a_declaration_without_window_fields_is_active_from_zero():
    d = parse_declaration(json.dumps({"node": "/old", "kp": 1.0, "kd": 2.0}))
    assert (d.state, d.active_from_ns, d.active_until_ns) == ("active", 0, None)


@pytest.mark.parametrize("field,value", [("state", "running"), ("active_from_s", -1.0),
                                         ("active_until_s", "soon"), ("active_from_s", float("nan")),
                                         ("node", 3)])
def test_a_bad_field_is_named(field, value):
    with pytest.raises(DeclarationError, match=field):
        parse_declaration(json.dumps({"node": "/a", field: value}))


def test_a_handover_at_T_gives_one_driver_at_every_step():
    r = Roster()
    r.add(2, _decl("/ours", 0.0, 3.0))
    r.add(2, _decl("/theirs", 3.0))
    for t in range(0, 6 * S, S // 4):
        assert r.problem(2, t) is None
        assert r.driver(2, t).node == ("/ours" if t < 3 * S else "/theirs")


def test_none_or_two_covering_is_a_problem_naming_them():
    r = Roster()
    r.add(2, _decl("/ours"))
    r.add(2, _decl("/theirs", 3.0))
    assert r.problem(2, 2 * S) is None
    why = r.problem(2, 3 * S)
    assert "2 controllers declare t = 3.000000 s" in why and "/ours" in why and "/theirs" in why
    r.add(2, _decl("/ours", 0.0, 2.0))                      # the newest declaration of a node counts
    gap = r.problem(2, int(2.5 * S))
    assert gap.startswith("no declared controller answers t = 2.500000 s")
    assert r.problem(1, 0) is None                          # a frame nobody declared: no rule
    assert r.forget(2, {"/theirs"}) == ["/ours"] and r.driver(2, 4 * S).node == "/theirs"


def test_the_monitors_choice_and_the_next_edge():
    """latest: the covering declaration, else the one that starts latest (a frame between two
    drivers is read by the incoming one); next_edge: the first window edge after t."""
    r = Roster()
    r.add(2, _decl("/ours", 0.0, 2.0))
    r.add(2, _decl("/theirs", 3.0))
    assert r.latest(2, S).node == "/ours" and r.latest(2, int(2.5 * S)).node == "/theirs"
    assert r.latest(1, 0) is None
    assert (r.next_edge(0), r.next_edge(2 * S), r.next_edge(3 * S)) == (2 * S, 3 * S, None)


def test_a_monitor_behind_the_plant_keeps_the_outgoing_driver_until_its_end():
    """The outgoing controller deactivated after the handover at 3 s: a monitor whose sim time
    is still 2.99 s when that declaration arrives reads the frame by the outgoing one (its ended
    window covers 2.99 s), and by the incoming one from 3 s."""
    r = Roster()
    r.add(2, _decl("/ours", 0.0, 3.0, state="inactive"))
    r.add(2, _decl("/theirs", 3.0))
    assert r.latest(2, int(2.99 * S)).node == "/ours" and r.latest(2, 3 * S).node == "/theirs"


def test_a_declaration_equal_to_the_last_changes_nothing():
    r = Roster()
    assert r.add(1, _decl("/a")) and not r.add(1, _decl("/a"))
    assert isinstance(r.driver(1, 0), Declaration)
