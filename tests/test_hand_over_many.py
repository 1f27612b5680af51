"""StepServer.hand_over_many (a co-hosted car's four answers handed over together) leaves the
loop exactly as four StepServer.hand_over calls in a row would: the voltages taken, the stamps
each slot got, the DDS copies expected, the answers of a slot with no subscription put in its
inbox to be judged; for an answer that is simply taken and for every kind that is not (not the
step served, not finite, another run's, older than a slot's latest in free-run, not served at
all). No DDS: the server's state is built here."""
import collections

import numpy as np
import pytest

from maglev_interfaces import contract, lockstep
from maglev_interfaces.codecs import JointStateCodec

RUN = "run@1"
CAR = 2
SLOTS = [(CAR, j) for j in range(1, 5)]


def _server(serving, dormant=(), got=None):
    s = lockstep.StepServer.__new__(lockstep.StepServer)
    s._serving_ns = serving
    s.frames = [(c, j) for c in (1, 2, 3) for j in range(1, 5)]
    s.offset = {slot: 16 * (slot[0] - 1) + 4 * (slot[1] - 1) for slot in s.frames}
    s.c_volt = {slot: JointStateCodec(contract.frame_magnet_names(slot[1]), fields=("effort",), frame_id=RUN)
                for slot in s.frames}
    s.got = dict(got or {})
    s._dormant = {slot: True for slot in dormant}
    s._handed = {slot: collections.deque() for slot in s.frames}
    s._inbox = {slot: collections.deque() for slot in s.frames}
    s.voltages = np.zeros(48)
    return s


def _state(s):
    return (s.voltages.tolist(), dict(s.got), {k: list(v) for k, v in s._handed.items()},
            {k: list(v) for k, v in s._inbox.items()})


def _answers(ns, bad=None, run_of=None):
    efforts, raws = [], []
    for j in range(1, 5):
        e = np.array([10.0 * j + k for k in range(4)])
        if bad == j:
            e[2] = np.nan
        codec = JointStateCodec(contract.frame_magnet_names(j), fields=("effort",),
                                frame_id="other@2" if run_of == j else RUN)
        efforts.append(e)
        raws.append(codec.encode_one(ns, e))
    return raws, efforts


CASES = {
    "taken": dict(serving=5_000_000, ns=5_000_000),
    "another step": dict(serving=5_000_000, ns=4_000_000),
    "not serving": dict(serving=lockstep._NOT_SERVING, ns=5_000_000),
    "a NaN in frame 3": dict(serving=5_000_000, ns=5_000_000, bad=3),
    "frame 2 of another run": dict(serving=5_000_000, ns=5_000_000, run_of=2),
    "dormant slots, one refused": dict(serving=5_000_000, ns=5_000_000, bad=4, dormant=[(CAR, 1), (CAR, 4)]),
    "free-run, older than frame 1's latest": dict(serving=None, ns=5_000_000, got={(CAR, 1): 6_000_000}),
    "free-run, newer": dict(serving=None, ns=5_000_000, got={(CAR, 1): 4_000_000}),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_hand_over_many_is_hand_over_of_each(case):
    c = CASES[case]
    raws, efforts = _answers(c["ns"], c.get("bad"), c.get("run_of"))
    one = _server(c["serving"], c.get("dormant", ()), c.get("got"))
    for slot, raw, e in zip(SLOTS, raws, efforts):
        one.hand_over(slot, c["ns"], raw, e)
    many = _server(c["serving"], c.get("dormant", ()), c.get("got"))
    many.hand_over_many(SLOTS, c["ns"], raws, efforts, np.concatenate(efforts))
    assert _state(many) == _state(one)
    if case == "taken":
        assert many.voltages[16:32].tolist() == np.concatenate(efforts).tolist()
        assert all(len(many._handed[s]) == 1 for s in SLOTS)
    if case.startswith("dormant"):
        assert len(many._inbox[(CAR, 4)]) == 1 and not many._handed[(CAR, 1)]
