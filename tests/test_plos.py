"""PLOS (guidance.followers.plos): the course command against hand-derived numbers, its invariants, its
parameter checks, and one helix lap over the real processes."""

from __future__ import annotations

import math

import pytest

from guidance.api import ParameterError, VehicleState
from guidance.followers.plos import Plos
from guidance.paths import Circle, Helix, Line

V, L, K = 0.5, 0.6, 2.0  # explicit values (not the defaults), so the numbers below stay hand-derived
PARAMS = {"v_path_mps": V, "lookahead_m": L, "cross_track_gain": K}


def state(x, y, z, psi=0.0) -> VehicleState:
    return VehicleState(0.0, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0, psi)


def plos(path, **overrides) -> Plos:
    f = Plos(path, {**PARAMS, **overrides})
    f.reset(state(*path.point(path.gamma_start)))
    return f


def x_line() -> Line:
    return Line(start=(0.0, 0.0, 3.0), direction=(1.0, 0.0, 0.0), length_m=20.0)


def test_offset_from_a_line_steers_toward_it_by_the_los_angle_plus_the_cross_track_term():
    f = plos(x_line())
    sp = f.update(state(2.0, -0.3, 3.4))  # 0.3 m right of the path (it lies to the left), 0.4 m above
    # closest point (2, 0, 3); VTP 0.6 m of arc ahead at (2.6, 0, 3): LOS angle atan2(0.3, 0.6)
    chi = math.atan2(0.3, 0.6) + math.atan(K * 0.3)
    assert f.gamma == pytest.approx(2.0, abs=1e-9)
    assert f.status().gamma_vtp == pytest.approx(2.6, abs=1e-9)
    assert sp.u == pytest.approx(V * math.cos(chi), abs=1e-12)
    assert sp.v == pytest.approx(V * math.sin(chi), abs=1e-12)  # toward the path: left, > 0
    assert sp.z == pytest.approx(3.0)  # z_d(γ*)
    assert sp.yaw == pytest.approx(0.0)  # tangent heading
    assert f.status()["cross_track_m"] == pytest.approx(0.3)


def test_the_command_is_mirrored_on_the_other_side_and_rotated_into_the_body_axes():
    f = plos(x_line())
    sp = f.update(state(2.0, 0.3, 3.0, psi=math.pi / 2))  # left of the path, facing +y
    chi = -(math.atan2(0.3, 0.6) + math.atan(K * 0.3))
    wx, wy = V * math.cos(chi), V * math.sin(chi)
    assert sp.u == pytest.approx(wy, abs=1e-12)  # body x is world +y
    assert sp.v == pytest.approx(-wx, abs=1e-12)  # body y (left) is world −x
    assert abs(sp.yaw - math.pi / 2) <= math.pi + 1e-12


def test_without_the_cross_track_term_it_is_pure_pursuit():
    f = plos(x_line(), cross_track_gain=0.0)
    sp = f.update(state(2.0, -0.3, 3.0))
    chi = math.atan2(0.3, 0.6)
    assert (sp.u, sp.v) == pytest.approx((V * math.cos(chi), V * math.sin(chi)), abs=1e-12)


def test_on_a_line_with_no_error_the_command_is_the_tangent_at_v_path():
    f = plos(Line(start=(1.0, 2.0, 3.0), direction=(1.0, 1.0, 0.0), length_m=10.0))
    p = f.path.point(4.0)
    sp = f.update(state(*p, psi=math.pi / 4))
    assert (sp.u, sp.v) == pytest.approx((V, 0.0), abs=1e-12)
    assert sp.yaw == pytest.approx(math.pi / 4)
    assert sp.z == pytest.approx(3.0)


def test_a_climbing_path_gets_the_horizontal_part_of_v_path():
    f = plos(Line(start=(0.0, 0.0, 3.0), direction=(1.0, 0.0, 1.0), length_m=10.0))
    sp = f.update(state(*f.path.point(2.0)))
    assert (sp.u, sp.v) == pytest.approx((V / math.sqrt(2.0), 0.0), abs=1e-12)
    assert sp.z == pytest.approx(3.0 + 2.0 / math.sqrt(2.0))


def test_on_a_circle_the_course_leads_the_tangent_by_the_chord_angle():
    """On the path the VTP is L of arc ahead: the LOS angle leads the tangent by L / (2R)."""
    radius = 3.0
    f = plos(Circle(radius_m=radius))
    g = 1.0
    sp = f.update(state(*f.path.point(g), psi=f.path.heading(g)))
    lead = math.atan2(sp.v, sp.u)
    assert lead == pytest.approx(L / (2.0 * radius), abs=1e-9)
    assert math.hypot(sp.u, sp.v) == pytest.approx(V)
    assert sp.yaw == pytest.approx(f.path.heading(g))


def test_helix_speed_altitude_and_yaw():
    h = Helix()
    f = plos(h)
    g = 2.0
    sp = f.update(state(*h.point(g), psi=h.heading(g)))
    assert math.hypot(sp.u, sp.v) == pytest.approx(V * 3.0 / math.sqrt(10.0))  # ‖p′_xy‖ / ‖p′‖
    assert sp.z == pytest.approx(h.point(g)[2])
    assert sp.yaw == pytest.approx(h.heading(g))


def test_progress_is_forward_only_and_the_yaw_stays_within_pi():
    h = Helix()
    f = plos(h)
    for g in (0.5, 1.0, 1.5):
        f.update(state(*h.point(g)))
    f.update(state(*h.point(0.7)))
    assert f.gamma == pytest.approx(1.5, abs=1e-6)
    for psi in (10.0, -25.0, 3 * math.pi + 0.1):
        sp = f.update(state(*h.point(1.5), psi=psi))
        assert abs(sp.yaw - psi) <= math.pi + 1e-12


@pytest.mark.parametrize("bad", [{"lookahed_m": 0.6}, {"lookahead_m": 0.0}, {"lookahead_m": -1.0},
                                 {"cross_track_gain": -0.1}, {"v_path_mps": 0.0}, {"rate_hz": 0.0},
                                 {"lookahead_m": "far"}])
def test_unknown_and_out_of_range_parameters_are_refused(bad):
    with pytest.raises(ParameterError):
        Plos(Helix(), bad)


def test_every_parameter_has_a_default():
    defaults = Plos.resolve_params({})
    assert set(defaults) == {"v_path_mps", "lookahead_m", "cross_track_gain", "rate_hz"}
    assert defaults["v_path_mps"] == 0.5 and defaults["rate_hz"] == 50.0


@pytest.mark.integration
def test_one_helix_lap_over_the_link(run_dir):
    from tools.flight import FlightConfig, fly

    m = fly(FlightConfig(follower="guidance.followers.plos:Plos", laps=1, start="hover", finish="hover"), run_dir)
    assert m["completed"], m.get("failure")
    # the first lap, from hover at the path start: measured 0.0375 m mean, 0.243 m max, 1.9° (2-lap flight)
    assert m["mean_distance_m"] < 0.06
    assert m["max_distance_m"] < 0.35
    assert m["mean_abs_yaw_error_deg"] < 5.0
