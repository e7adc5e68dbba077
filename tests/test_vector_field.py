"""The vector-field follower (guidance.followers.vector_field): the field against hand-derived numbers,
its invariants (speed V everywhere, convergence far away, circulation on the path), its parameter
checks, and one helix lap over the real processes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from guidance.api import ParameterError, VehicleState
from guidance.followers.vector_field import VectorField
from guidance.paths import Circle, Helix, Line

V, K, TAU = 0.5, 6.0, 0.32
PARAMS = {"v_path_mps": V, "field_gain": K, "tangent_lead_s": TAU}


def state(x, y, z, psi=0.0) -> VehicleState:
    return VehicleState(0.0, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0, psi)


def field(path, **overrides) -> VectorField:
    f = VectorField(path, {**PARAMS, **overrides})
    f.reset(state(*path.point(path.gamma_start)))
    return f


def x_line() -> Line:
    return Line(start=(0.0, 0.0, 3.0), direction=(1.0, 0.0, 0.0), length_m=20.0)


def blend(d: float, k: float = K) -> tuple[float, float]:
    g = 2.0 / math.pi * math.atan(k * d)
    return g, math.sqrt(1.0 - g * g)


def test_beside_a_line_the_field_mixes_the_normal_and_the_tangent_by_the_distance():
    f = field(x_line())
    sp = f.update(state(2.0, -0.3, 3.0))  # 0.3 m to the right of the path
    g, h = blend(0.3)  # atan(1.8): G = 0.677, H = 0.736
    assert g == pytest.approx(0.6772, abs=1e-4)
    assert sp.u == pytest.approx(V * h, abs=1e-12)  # along the tangent
    assert sp.v == pytest.approx(V * g, abs=1e-12)  # toward the path (left)
    assert sp.z == pytest.approx(3.0)
    assert sp.yaw == pytest.approx(0.0)
    assert f.status()["blend_g"] == pytest.approx(g)


def test_below_a_line_the_horizontal_command_slows_and_the_altitude_is_the_paths():
    f = field(x_line())
    sp = f.update(state(2.0, 0.0, 2.5))  # 0.5 m below: the converging part is vertical
    g, h = blend(0.5)
    assert (sp.u, sp.v) == pytest.approx((V * h, 0.0), abs=1e-12)
    assert f.status()["field_z"] == pytest.approx(V * g)
    assert sp.z == pytest.approx(3.0)


def test_the_field_is_rotated_into_the_body_axes_by_the_yaw():
    f = field(x_line())
    sp = f.update(state(2.0, -0.3, 3.0, psi=math.pi / 2))
    g, h = blend(0.3)
    assert sp.u == pytest.approx(V * g, abs=1e-12)  # body x = world +y
    assert sp.v == pytest.approx(-V * h, abs=1e-12)  # body y = world −x


def test_far_away_it_heads_straight_for_the_closest_point():
    f = field(x_line())
    sp = f.update(state(5.0, -200.0, 3.0))
    assert f.status()["blend_g"] > 0.999
    assert math.atan2(sp.v, sp.u) == pytest.approx(math.pi / 2, abs=0.05)


def test_on_the_path_the_command_is_the_led_tangent_at_v():
    """On a circle of radius R the tangent V τ of arc ahead is turned by V τ / R."""
    radius = 3.0
    f = field(Circle(radius_m=radius))
    g = 1.0
    sp = f.update(state(*f.path.point(g), psi=f.path.heading(g)))
    assert math.hypot(sp.u, sp.v) == pytest.approx(V)
    assert math.atan2(sp.v, sp.u) == pytest.approx(V * TAU / radius, abs=1e-9)
    assert sp.yaw == pytest.approx(f.path.heading(g))
    plain = field(Circle(radius_m=radius), tangent_lead_s=0.0)
    sp = plain.update(state(*plain.path.point(g), psi=plain.path.heading(g)))
    assert (sp.u, sp.v) == pytest.approx((V, 0.0), abs=1e-12)


def test_the_field_has_speed_v_everywhere_around_a_helix():
    h = Helix()
    rng = np.random.default_rng(3)
    for _ in range(50):
        f = field(h)
        g = rng.uniform(0.2, 5.0)
        p = np.array(h.point(g)) + rng.normal(0.0, 0.3, 3)
        f.gamma_prev = g - 0.3  # near the right turn of the helix
        f.update(state(*p))
        st = f.status()
        assert math.sqrt(st["field_x"] ** 2 + st["field_y"] ** 2 + st["field_z"] ** 2) == pytest.approx(V)


def test_helix_on_the_path_climbs_along_the_tangent():
    h = Helix()
    f = field(h, tangent_lead_s=0.0)
    g = 2.0
    sp = f.update(state(*h.point(g), psi=h.heading(g)))
    assert (sp.u, sp.v) == pytest.approx((V * 3.0 / math.sqrt(10.0), 0.0), abs=1e-9)
    assert f.status()["field_z"] == pytest.approx(V / math.sqrt(10.0))
    assert sp.z == pytest.approx(h.point(g)[2])


def test_progress_is_forward_only_and_the_yaw_stays_within_pi():
    h = Helix()
    f = field(h)
    for g in (0.5, 1.0, 1.5):
        f.update(state(*h.point(g)))
    f.update(state(*h.point(0.7)))
    assert f.gamma == pytest.approx(1.5, abs=1e-6)
    for psi in (10.0, -25.0, 3 * math.pi + 0.1):
        assert abs(f.update(state(*h.point(1.5), psi=psi)).yaw - psi) <= math.pi + 1e-12


@pytest.mark.parametrize("bad", [{"field_gian": 6.0}, {"field_gain": 0.0}, {"field_gain": -2.0},
                                 {"tangent_lead_s": -0.1}, {"v_path_mps": -0.5}, {"rate_hz": 5000.0}])
def test_unknown_and_out_of_range_parameters_are_refused(bad):
    with pytest.raises(ParameterError):
        VectorField(Helix(), bad)


def test_every_parameter_has_a_default():
    defaults = VectorField.resolve_params({})
    assert set(defaults) == {"v_path_mps", "field_gain", "tangent_lead_s", "rate_hz"}


@pytest.mark.integration
def test_one_helix_lap_over_the_link(run_dir):
    from tools.flight import FlightConfig, fly

    m = fly(FlightConfig(follower="guidance.followers.vector_field:VectorField", laps=1, start="hover",
                         finish="hover"), run_dir)
    assert m["completed"], m.get("failure")
    # the first lap, from hover at the path start: measured 0.0223 m mean, 0.217 m max, 1.9° (2-lap flight)
    assert m["mean_distance_m"] < 0.04
    assert m["max_distance_m"] < 0.3
    assert m["mean_abs_yaw_error_deg"] < 5.0
