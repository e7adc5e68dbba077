"""3D-NLGL (Algorithm 3) and 3D Carrot-Chasing (Algorithm 4) on the helix and on a polyline."""

import math

import pytest

from guidance.followers import follower_params, make_follower
from guidance.paths import Helix, Path, Polyline
from quadpath_interfaces.records import VehicleState

L = 0.59
V = 0.5


def state(x, y, z, psi=0.0, t=0.0) -> VehicleState:
    return VehicleState(t, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0, psi)


def follower(name, path=None):
    f = make_follower(name, path or Helix(), follower_params(name))
    f.reset(state(3, 0, 3))
    return f


def test_table4_parameters():
    assert follower_params("nlgl")["lookahead_m"] == L
    assert follower_params("carrot")["carrot_arc_m"] == L
    assert follower_params("nlgl")["v_path_mps"] == V


def test_nlgl_vtp_is_at_distance_L_ahead_on_the_path():
    f = follower("nlgl")
    p = (3.05, 0.02, 3.01)
    sp = f.update(state(*p, psi=math.pi / 2))
    g = f.status().gamma_vtp
    vtp = f.path.point(g)
    assert math.dist(p, vtp) == pytest.approx(L, abs=1e-9)
    assert g > f.gamma  # ahead of the closest point
    assert sp.v == 0.0
    assert sp.z == pytest.approx(f.path.point(f.gamma)[2])  # z_ref = z_d(γ_dmin)
    d_xy = math.hypot(vtp[0] - p[0], vtp[1] - p[1])
    assert sp.u == pytest.approx(V * d_xy / L)  # line 11
    assert sp.yaw == pytest.approx(math.atan2(vtp[1] - p[1], vtp[0] - p[0]))


def test_carrot_vtp_is_delta_along_the_arc():
    f = follower("carrot")
    p = (3.05, 0.02, 3.01)
    sp = f.update(state(*p, psi=math.pi / 2))
    arc = f.path.arc_length(f.gamma, f.status().gamma_vtp)
    assert arc == pytest.approx(L, abs=1e-12)
    vtp = f.path.point(f.status().gamma_vtp)
    d = math.dist(p, vtp)
    assert sp.u == pytest.approx(V * math.hypot(vtp[0] - p[0], vtp[1] - p[1]) / d)  # line 8: ≤ V
    assert sp.u <= V


@pytest.mark.parametrize("name", ["nlgl", "carrot"])
def test_progress_is_forward_only(name):
    """Moving back along the path never moves the closest point back (γ_prev is the search's start)."""
    f = follower(name)
    h = f.path
    for g in (0.5, 1.0, 1.5):
        f.update(state(*h.point(g)))
    high = f.gamma
    f.update(state(*h.point(0.7)))  # the vehicle is pushed back
    assert f.gamma >= high - 1e-12
    assert f.gamma == pytest.approx(1.5, abs=1e-6)


@pytest.mark.parametrize("name", ["nlgl", "carrot"])
def test_yaw_reference_stays_within_pi_of_the_yaw(name):
    f = follower(name)
    for psi in (10.0, -25.0, 3 * math.pi + 0.1):
        sp = f.update(state(3.0, 0.01, 3.0, psi=psi))
        assert abs(sp.yaw - psi) <= math.pi + 1e-12
        assert math.cos(sp.yaw) == pytest.approx(math.cos(math.pi / 2), abs=0.2)  # toward the tangent


def test_nlgl_far_from_the_path_aims_at_the_closest_point():
    f = follower("nlgl")
    p = (6.0, 0.0, 3.0)  # 3 m from the start of the helix, farther than L
    sp = f.update(state(*p, psi=math.pi))
    assert f.status().gamma_vtp == f.gamma == pytest.approx(0.0, abs=1e-9)
    assert sp.yaw == pytest.approx(math.pi)  # straight back to (3, 0, 3)
    assert sp.u == pytest.approx(V * 3.0 / L)  # line 11 as printed: faster the farther it is


def test_carrot_far_from_the_path_still_chases_delta_ahead():
    f = follower("carrot")
    p = (6.0, 0.0, 3.0)
    sp = f.update(state(*p, psi=math.pi))
    assert f.path.arc_length(f.gamma, f.status().gamma_vtp) == pytest.approx(L)
    assert 0.0 < sp.u <= V


def test_vtp_directly_above_keeps_the_heading():
    """A vertical path: the VTP is straight up, atan2 is undefined, the yaw reference holds."""
    f = follower("carrot", Polyline([(0, 0, 1), (0, 0, 10)]))
    sp = f.update(state(0.0, 0.0, 2.0, psi=0.3))
    assert sp.yaw == pytest.approx(0.3)
    assert sp.u == pytest.approx(0.0)


def test_followers_work_on_a_polyline():
    path = Polyline([(0, 0, 3), (5, 0, 3), (5, 5, 3)])
    f = make_follower("nlgl", path, follower_params("nlgl"))
    f.reset(state(0, 0, 3))
    sp = f.update(state(4.8, 0.1, 3.0))
    vtp = path.point(f.status().gamma_vtp)
    assert vtp[0] == pytest.approx(5.0) and vtp[1] > 0.0  # around the corner
    assert math.dist((4.8, 0.1, 3.0), vtp) == pytest.approx(L, abs=1e-9)
    assert sp.yaw > 0.0


def test_helix_closed_form_searches_match_the_generic_ones():
    h = Helix()
    for p, lo in (((3.2, 0.1, 3.05), 0.0), ((0.5, 0.0, 3.0), 0.0), ((-2.0, -2.5, 9.0), 2.0), ((6, 0, 3), 0.0)):
        fast, generic = h.closest(p, lo), Path.closest(h, p, lo)
        assert fast.distance <= generic.distance + 1e-9
        assert fast.distance == pytest.approx(generic.distance, abs=1e-3)
        assert Helix.first_at_distance(h, p, fast.gamma, L) == pytest.approx(
            Path.first_at_distance(h, p, fast.gamma, L), abs=1e-6)


def test_helix_geometry():
    h = Helix()
    assert h.point(0.0) == (3.0, 0.0, 3.0)
    assert h.tangent(0.0) == pytest.approx((0.0, 3.0, 1.0))
    assert h.heading(0.0) == pytest.approx(math.pi / 2)
    assert h.arc_length(0.0, 2 * math.pi) == pytest.approx(2 * math.pi * math.sqrt(10.0))
    assert h.gamma_after_arc(1.0, math.sqrt(10.0)) == pytest.approx(2.0)
    assert h.closest((3.0, 0.0, 3.0 + 2 * math.pi), 0.0).gamma == pytest.approx(2 * math.pi)


def test_polyline_geometry():
    pl = Polyline([(0, 0, 3), (5, 0, 3), (5, 5, 3)])
    assert pl.length == pytest.approx(10.0)
    assert pl.closest((4, 1, 3)).distance == pytest.approx(1.0)
    assert pl.closest((6, 3, 3), 6.0).gamma == pytest.approx(8.0)
    assert pl.closest((4, 0, 3), 6.0).gamma == pytest.approx(6.0)  # forward-only: not back to 4
