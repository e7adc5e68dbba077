"""The paths behind ``guidance.api.Path``: derivatives, arc length, closed-form searches against the
generic ones, forward progress on self-approaching curves, courses and their specs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from guidance.parameters import ParameterError
from guidance.paths import Circle, Helix, Lemniscate, Line, Polyline, RunOut, Waypoints, path_from_description
from guidance.paths.base import PROGRESS_MARGIN_M, RUN_OUT_M, ClosestPoint, Path
from guidance.registry import build_course, build_path

BUILT_IN = ("helix", "line", "circle", "lemniscate", "waypoints")


def finite_difference(f, g: float, h: float = 1e-5) -> np.ndarray:
    return (np.array(f(g + h)) - np.array(f(g - h))) / (2.0 * h)


@pytest.mark.parametrize("name", BUILT_IN)
def test_tangent_and_curvature_are_the_derivatives_of_the_point(name):
    course = build_path(name).for_laps(1.0)
    for g in np.linspace(course.gamma_start + 0.01, course.gamma_start + course.lap_gamma - 0.01, 40):
        assert np.allclose(course.tangent(g), finite_difference(course.point, g), atol=1e-7)
        assert np.allclose(course.curvature(g), finite_difference(course.tangent, g), atol=1e-6)


@pytest.mark.parametrize("name", BUILT_IN)
def test_vectorised_points_match_point(name):
    course = build_path(name).for_laps(1.0)
    g = np.linspace(course.gamma_start, course.gamma_end, 57)
    assert np.allclose(course.points(g), [course.point(float(x)) for x in g], atol=1e-6)


@pytest.mark.parametrize("name", BUILT_IN)
def test_arc_length_is_the_integral_of_the_speed(name):
    course = build_path(name).for_laps(1.0)
    g = np.linspace(course.gamma_start, course.gamma_start + course.lap_gamma, 2001)
    speed = np.linalg.norm([course.tangent(float(x)) for x in g], axis=1)
    integral = float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(g)))
    assert course.arc_length(g[0], g[-1]) == pytest.approx(integral, rel=1e-4)
    half = course.gamma_after_arc(g[0], 0.5 * integral)
    assert course.arc_length(g[0], half) == pytest.approx(0.5 * integral, rel=1e-4)


def test_the_spline_and_the_line_are_parametrised_by_arc_length():
    for path in (Waypoints(), Line()):
        for g in np.linspace(0.0, path.gamma_end, 33):
            assert np.linalg.norm(path.tangent(g)) == pytest.approx(1.0, abs=1e-9)


def test_the_spline_passes_through_its_waypoints():
    pts = [[0, 0, 3], [5, 1, 3.5], [7, 6, 4], [2, 9, 4]]
    path = Waypoints(pts)
    for w, g in zip(pts, path.waypoint_gammas):
        assert path.point(g) == pytest.approx(tuple(map(float, w)), abs=1e-9)
    assert path.curvature(0.5 * path.gamma_end) != (0.0, 0.0, 0.0)


def test_a_closed_spline_is_periodic_and_smooth_across_its_seam():
    path = Waypoints([[3, 0, 3], [0, 3, 3.5], [-3, 0, 3], [0, -3, 2.5]], closed=True)
    assert path.periodic and path.lap_gamma == pytest.approx(path.gamma_end)
    end = path.lap_gamma
    for a, b in ((path.point(0.0), path.point(end)), (path.tangent(1e-9), path.tangent(end - 1e-9))):
        assert a == pytest.approx(b, abs=1e-6)
    assert path.for_laps(2.0).point(end + 1.0) == pytest.approx(path.point(1.0), abs=1e-9)


@pytest.mark.parametrize("path,probe", [
    (Helix(), (3.4, 0.9, 4.1)), (Circle(radius_m=2.0, centre=(1.0, -1.0)), (2.9, -0.4, 3.3)),
    (Line(), (4.0, 2.5, 4.0)), (Polyline([[0, 0, 3], [5, 0, 3], [5, 5, 4]]), (4.2, 0.9, 3.2)),
])
def test_closed_form_closest_points_agree_with_the_generic_search(path, probe):
    exact = path.closest(probe)
    generic = Path.closest(path, probe)  # the base class's sample table + Newton refinement
    assert exact.distance == pytest.approx(generic.distance, abs=1e-6)
    assert path.point(exact.gamma) == pytest.approx(exact.point)


def test_progress_never_jumps_to_the_other_lobe_of_a_figure_eight():
    """Flying the lemniscate through its crossing, forward progress stays on the lobe being flown
    (a global closest point from γ_prev would jump to the later pass through the centre)."""
    for form in ("gerono", "bernoulli"):
        course = Lemniscate(form=form).for_laps(2.0)
        gamma, previous = 0.0, 0.0
        for g in np.linspace(0.0, 2.0 * course.lap_gamma, 4001):
            p = np.array(course.point(g)) + np.array([0.02 * math.sin(7 * g), 0.03 * math.cos(5 * g), 0.01])
            c = course.progress(tuple(p), gamma)
            assert c.gamma >= previous - 1e-12  # forward only
            assert abs(c.gamma - g) < 0.1, (form, g, c.gamma)  # on the same pass, never the other lobe
            gamma = previous = c.gamma
        # at the crossing every later pass is as near: a global search may take any; progress takes this one
        crossing = course.point(0.5 * math.pi)
        assert course.progress(crossing, 0.5 * math.pi - 0.01).gamma == pytest.approx(0.5 * math.pi, abs=1e-6)


def test_progress_window_covers_every_nearer_point():
    """Anything closer than p(γ_prev) lies within 2 d of it: the window must reach it."""
    path = Waypoints()
    g0 = 3.0
    p = np.array(path.point(g0)) + np.array([0.0, 0.0, 1.0])  # 1 m above the path
    c = path.progress(tuple(p), g0)
    window = path.closest(tuple(p), g0, path.gamma_after_arc(g0, 2.0 * 1.0 + PROGRESS_MARGIN_M))
    assert c.distance == pytest.approx(window.distance) and c.distance <= 1.0 + 1e-9


def test_a_periodic_course_extends_to_the_laps_plus_a_run_out():
    helix = Helix()
    assert helix.for_laps(2.0).gamma_end == 2.0 * math.pi * 2.0 + 1.0  # the course of every helix flight
    circle = Circle().for_laps(3.0)
    assert circle.gamma_end == pytest.approx(2.0 * math.pi * 3.0 + 1.0)
    assert circle.point(2.0 * math.pi * 2.5) == pytest.approx(Circle().point(math.pi))


def test_an_open_course_runs_straight_out_past_its_end():
    line = Line(start=(0, 0, 3), direction=(1, 0, 0), length_m=10.0)
    course = line.for_laps(1.0)
    assert isinstance(course, RunOut) and course.lap_gamma == pytest.approx(10.0)
    assert course.gamma_end == pytest.approx(10.0 + RUN_OUT_M)
    assert course.point(11.0) == pytest.approx((11.0, 0.0, 3.0))
    assert course.curvature(11.0) == (0.0, 0.0, 0.0)
    assert course.closest((11.5, 0.3, 3.0)).gamma == pytest.approx(11.5)
    assert course.first_at_distance((9.5, 0.0, 3.0), 9.5, 1.0) == pytest.approx(10.5)
    with pytest.raises(ValueError, match="open"):
        line.for_laps(2.0)


def test_a_spline_course_runs_out_along_its_last_tangent():
    course = Waypoints().for_laps(1.0)
    end = course.lap_gamma
    t = np.array(course.tangent(end - 1e-9))
    assert np.array(course.point(end + 1.0)) == pytest.approx(np.array(course.point(end)) + t, abs=1e-6)


@pytest.mark.parametrize("name", BUILT_IN + ("polyline",))
def test_a_course_is_rebuilt_exactly_from_its_spec(name):
    params = {"waypoints": [[0, 0, 3], [4, 0, 3], [4, 4, 3.5]]} if name == "polyline" else {}
    course = build_path(name, params).for_laps(1.0)
    again = build_course(course.describe())
    assert again.describe() == course.describe()
    assert again.gamma_end == course.gamma_end and again.lap_gamma == course.lap_gamma
    g = np.linspace(course.gamma_start, course.gamma_end, 11)
    assert np.array_equal(again.points(g), course.points(g))
    assert path_from_description(course.describe()).describe() == course.describe()


def test_path_parameters_are_declared_and_checked():
    assert build_path("circle", {"radius_m": "4.5"}).radius == 4.5
    with pytest.raises(ParameterError, match="radius_m") as err:
        build_path("helix", {"radius": 3.0})
    assert "unknown parameter 'radius'" in str(err.value) and "radius_m" in str(err.value)
    with pytest.raises(ParameterError, match="radius_m"):
        build_path("helix", {"radius_m": -1.0})
    with pytest.raises(ParameterError, match="form"):
        build_path("lemniscate", {"form": "bowtie"})
    with pytest.raises(ParameterError, match="direction"):
        build_path("line", {"direction": [0, 0, 0]})


def test_the_helix_keeps_the_papers_equation():
    h = Helix()
    assert (h.radius, h.climb, h.z0) == (3.0, 1.0, 3.0)  # eq. (44): A = 3 m, c = 1 m/rad, z0 = 3 m
    assert h.point(math.pi / 2) == pytest.approx((0.0, 3.0, 3.0 + math.pi / 2))
    assert isinstance(h.progress((3.0, 0.0, 3.0), 0.0), ClosestPoint)


def test_waypoint_files_in_both_frames(tmp_path):
    text = tmp_path / "route.txt"
    text.write_text("# x y z\n0 0 3\n4 0 3\n4 4 4\n")
    ned = tmp_path / "route.json"
    ned.write_text('{"frame": "ned", "waypoints": [[0, 0, -3], [4, 0, -3], [4, -4, -4]]}')
    assert build_path("waypoints", {"waypoints": str(text)}).params["waypoints"] == \
        build_path("waypoints", {"waypoints": str(ned)}).params["waypoints"]
    with pytest.raises(ParameterError, match="route"):
        build_path("waypoints", {"waypoints": str(tmp_path / "route.missing")})
