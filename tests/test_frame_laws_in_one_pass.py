"""The co-hosted data path evaluates a car's four PD laws in one pass over its 16 magnets
(maglev_controller.data_path.ControllerIO._answer_pd): what is checked is that it gives each
frame's voltages bit for bit as that frame's own law (maglev_core.laws.PDLaw.voltages) does,
tolerance 0 (np.array_equal), with frames of different gains and loads, after a gain change and
after a load change (the one-pass terms are rebuilt when a law's gains or feedforward change);
and that it stands aside (the per-frame path answers) for a law that is not exactly our PD, a
frame outside its window, a fault given to it, or a stamp said again.
"""
from types import SimpleNamespace

import numpy as np
import pytest

from maglev_controller.data_path import ControllerIO
from maglev_core.laws import PDLaw, PIDLaw
from maglev_core.model import AeroLoad, Gains, load_vehicle_params
from maglev_interfaces.participants import AnswerStamps


class _Frame(SimpleNamespace):
    """What the one-pass path reads of a frame node, and what it hands back."""

    def covers(self, ns):
        return self.window[0] <= ns < self.window[1]

    def answer_with(self, ns, pos, vel, v, hand=True):
        self.stamps.dt(ns)
        self.answers.append(v.copy())
        return b"raw%d" % len(self.answers)


def _io(laws):
    io = ControllerIO.__new__(ControllerIO)      # no ROS: only the one-pass path is exercised
    io._pd_terms = None
    io._hand_many = None
    io.controllers = [_Frame(law=law, sl=slice(4 * j, 4 * j + 4), faults=(),
                             window=(0, 1 << 62), stamps=AnswerStamps(), answers=[])
                      for j, law in enumerate(laws)]
    return io


def _laws(p, gains, loads):
    out = []
    for j, (g, ld) in enumerate(zip(gains, loads), start=1):
        law = PDLaw(p, j, Gains(*g))
        law.set_load(ld)
        out.append(law)
    return out


def _check(io, laws, rng, ns):
    p = laws[0].params
    pos = p.delta0 + 1e-4 * rng.standard_normal(16)
    vel = 1e-3 * rng.standard_normal(16)
    assert io._all_plain_pd(ns)
    io._answer_pd(ns, pos, vel)
    for j, (c, law) in enumerate(zip(io.controllers, laws)):
        expect = law.voltages(pos[4 * j:4 * j + 4], vel[4 * j:4 * j + 4], 1e-3)
        assert np.array_equal(c.answers[-1], expect), (j, c.answers[-1] - expect)


def test_one_pass_is_each_frames_law_bit_for_bit():
    p = load_vehicle_params()
    rng = np.random.default_rng(7)
    gains = [(1800.0, 200.0), (1500.0, 180.0), (2100.3, 211.7), (1799.9, 199.99)]
    loads = [AeroLoad(53809.0, 0.0), AeroLoad(9000.0, 1.2e5), AeroLoad(31000.0, -4e4), AeroLoad(0.0, 0.0)]
    laws = _laws(p, gains, loads)
    io = _io(laws)
    for k in range(1, 20):
        _check(io, laws, rng, k * 1_000_000)
    laws[2].set_gains(Gains(900.0, 90.0))             # a gain changed (ros2 param set)
    _check(io, laws, rng, 20 * 1_000_000)
    laws[0].set_load(AeroLoad(60000.0, 2e4))          # the next load sample
    _check(io, laws, rng, 21 * 1_000_000)


@pytest.mark.parametrize("why", ["pid", "window", "again", "fault"])
def test_one_pass_stands_aside(why):
    p = load_vehicle_params()
    laws = _laws(p, [(1800.0, 200.0)] * 4, [AeroLoad(0.0, 0.0)] * 4)
    if why == "pid":
        laws[1] = PIDLaw(p, 2, Gains(1800.0, 200.0, 10.0))
    io = _io(laws)
    c = io.controllers[3]
    if why == "window":
        c.window = (5_000_000, 1 << 62)
    elif why == "again":
        c.stamps.dt(1_000_000)                        # frame 4 answered this stamp already
    elif why == "fault":
        c.faults = ("a fault reported to the controller",)
    assert not io._all_plain_pd(1_000_000)


def test_a_co_hosted_cars_frames_are_handed_over_together():
    """Co-hosted with the plant (a hand_over_many given), the one-pass path publishes each
    frame's answer and then hands the car's over in one call: every frame's slot, its bytes and
    its voltages, and the car's 16 voltages for the one finiteness check, bit for bit."""
    p = load_vehicle_params()
    laws = _laws(p, [(1800.0, 200.0), (1500.0, 180.0), (2100.3, 211.7), (1799.9, 199.99)],
                 [AeroLoad(53809.0, 0.0)] * 4)
    io = _io(laws)
    for j, c in enumerate(io.controllers, start=1):
        c.slot = (2, j)
    handed = []
    io._hand_many = lambda slots, ns, raws, efforts, values: handed.append((slots, ns, raws, efforts, values))
    io._slots = [c.slot for c in io.controllers]
    rng = np.random.default_rng(3)
    _check(io, laws, rng, 1_000_000)
    (slots, ns, raws, efforts, values), = handed
    assert slots == [(2, 1), (2, 2), (2, 3), (2, 4)] and ns == 1_000_000 and raws == [b"raw1"] * 4
    for c, e in zip(io.controllers, efforts):
        assert np.array_equal(e, c.answers[-1])
    assert np.array_equal(values, np.concatenate(efforts))
