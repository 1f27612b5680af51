"""wait.Batcher: consumers of the 1 kHz streams nap between drains, never longer than a
share of the slack their producer gives them at the rate they measure."""
import pytest

from maglev_interfaces import wait


def test_nap_is_the_period_until_a_rate_is_known():
    b = wait.Batcher(0.004, budget=50)
    assert b.nap(0) == pytest.approx(0.004)
    assert b.naps == 1


def test_nap_is_capped_by_the_budget_at_the_measured_rate():
    """50 steps of window, a quarter of it: at ~10 000 steps per s the nap is at most ~1.25 ms,
    whatever the configured period (a fast loop never waits for the consumer)."""
    b = wait.Batcher(0.5, budget=50, share=0.25)
    b.nap(0)                       # first call: no rate yet, the full period (0.5 s)
    progress = 0
    for _ in range(5):
        progress += 10_000 * 0.5   # as if 10 000 steps/s went by during each nap
        s = b.nap(progress)
    assert b.rate > 1000
    assert s == pytest.approx(0.25 * 50 / b.rate)
    assert s < 0.5


def test_a_zero_period_never_sleeps_and_bad_periods_are_refused():
    b = wait.Batcher(0.0, budget=50)
    assert b.nap(10) == 0.0 and b.naps == 0
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="batch period"):
            wait.Batcher(bad, budget=50)
