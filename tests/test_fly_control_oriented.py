"""Integration: Backstepping and Feedback Linearisation over real UDP in lockstep with zero link
latency (issue 3): thrust and torques through SET_ACTUATOR_CONTROL_TARGET at 250 Hz on ODOMETRY."""

from __future__ import annotations

import pytest

from tools.flight import FlightConfig, fly

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("follower, variants", [
    ("backstepping", {"path_frame", "r1d_sign", "omega_vee", "timing_law", "yaw_feedforward"}),
    ("feedback-linearisation", {"theta_dot_row", "yaw_rate_reference", "speed_reference"}),
])
def test_two_helix_laps_far_inside_the_paper(follower, variants, run_dir):
    m = fly(FlightConfig(follower=follower, laps=2, start="hover", finish="hover", latency_ms=0.0), run_dir)
    assert m["completed"], m.get("failure")
    assert m["follower_rate_hz"] == 250.0
    assert m["mean_distance_m"] < 0.005  # drag-free plant: far better than the paper's 1.6 / 7.8 mm
    assert m["mean_abs_yaw_error_deg"] < 1.0
    assert m["lap_time_s"] == pytest.approx(2 * 3.141592653589793 * 3.0 / 0.5, rel=0.02)  # γ̇ = V_path / A
    assert set(m["variants"]) == variants  # each misprint's reading is named in the metrics
    assert all(v in ("consistent", "improved", "printed") for v in m["variants"].values())


def test_a_printed_variant_is_selectable_and_reported(run_dir):
    m = fly(FlightConfig(follower="backstepping", laps=0.25, follower_set={"omega_vee": "printed"}), run_dir)
    assert m["completed"], m.get("failure")
    assert m["variants"]["omega_vee"] == "printed"
    assert m["variants"]["r1d_sign"] == "consistent"
