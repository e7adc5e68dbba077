"""The guidance's last sample under a simulated-time limit (guidance.flight_plan.reaches_time_limit).

The simulator stops once its time reaches the limit (t ≥ limit − 1e-9 after a step) and never sends
the samples at or past it, so the guidance must end with the sample before them."""

from __future__ import annotations

import pytest

from guidance.flight_plan import reaches_time_limit


@pytest.mark.parametrize(("t", "interval", "limit", "last"), [
    (7.98, 0.02, 8.0, True),  # the next (8.00) is the simulator's stopping time: never sent
    (7.96, 0.02, 8.0, False),  # 7.98 still comes
    (0.1 * 3, 0.1, 0.4, True),  # 0.30000000000000004 + 0.1: rounding either way still ends here
    (14.99, 0.01, 15.0, True),  # a 100 Hz follower
    (14.98, 0.01, 15.0, False),
    (20.0, 0.02, 15.0, True),  # past it already
])
def test_the_last_sample_is_the_one_whose_successor_the_simulator_never_sends(t, interval, limit, last):
    assert reaches_time_limit(t, interval, limit) is last
