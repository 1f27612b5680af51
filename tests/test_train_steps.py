"""maglev_monitor.train_steps.TrainSteps: a train's step out of its cars' gaps messages, the
monitor's assembly (plain Python). Exact: the gaps are only moved, never computed."""
import numpy as np

from maglev_monitor.train_steps import MAX_PENDING, TrainSteps


def _g(car, ns):
    return np.full(2, 10.0 * car + ns)


def test_a_step_is_given_once_every_cars_gaps_are_in_in_car_order_whatever_their_order():
    s = TrainSteps(3)
    assert s.add(2, 5, _g(2, 5)) == (None, [])
    assert s.add(0, 5, _g(0, 5)) == (None, [])
    assert 5 in s and len(s) == 1
    (ns, gaps), gone = s.add(1, 5, _g(1, 5))
    assert ns == 5 and gone == []
    np.testing.assert_array_equal(gaps, np.concatenate([_g(0, 5), _g(1, 5), _g(2, 5)]))
    assert 5 not in s and len(s) == 0


def test_cars_drained_one_topic_after_another_give_every_step_in_stamp_order():
    """The monitor takes all of car 1's queue, then car 2's, then car 3's."""
    s = TrainSteps(3)
    got = []
    for car in range(3):
        for ns in range(10):
            done, gone = s.add(car, ns, _g(car, ns))
            assert gone == []
            if done is not None:
                got.append(done[0])
    assert got == list(range(10)) and len(s) == 0


def test_the_same_cars_gaps_said_again_count_once_and_the_newer_stands():
    s = TrainSteps(2)
    s.add(0, 1, _g(0, 1))
    assert s.add(0, 1, _g(0, 99)) == (None, [])      # not complete: car 1 still missing
    (ns, gaps), _ = s.add(1, 1, _g(1, 1))
    np.testing.assert_array_equal(gaps, np.concatenate([_g(0, 99), _g(1, 1)]))


def test_an_older_stamp_still_incomplete_when_a_later_one_completes_is_given_up_naming_its_missing_car():
    s = TrainSteps(3)
    s.add(0, 1, _g(0, 1))
    s.add(2, 1, _g(2, 1))              # car 1 (index 1) of stamp 1 never comes
    s.add(0, 2, _g(0, 2))
    s.add(1, 2, _g(1, 2))
    done, gone = s.add(2, 2, _g(2, 2))
    assert done[0] == 2 and gone == [(1, 1)]
    assert len(s) == 0


def test_stamps_first_seen_out_of_order_are_still_given_up_when_a_later_one_completes():
    s = TrainSteps(2)
    s.add(0, 7, _g(0, 7))
    s.add(0, 3, _g(0, 3))              # seen after 7: the held stamps are no longer sorted
    s.add(0, 5, _g(0, 5))
    done, gone = s.add(1, 5, _g(1, 5))
    assert done[0] == 5 and gone == [(3, 1)]
    assert 7 in s and len(s) == 1


def test_a_publisher_that_never_completes_a_step_is_bounded_and_every_stamp_dropped_is_said():
    s = TrainSteps(2)
    gone = []
    for ns in range(MAX_PENDING + 5):
        done, g = s.add(0, ns, _g(0, ns))
        assert done is None
        gone += g
    assert len(s) == MAX_PENDING
    assert gone == [(t, 1) for t in range(5)]
    s.clear()
    assert len(s) == 0
