"""A simulator reset between campaign runs (sitl.simulation): a run flies the same whatever flew
before it on the stack and whenever its reset came — the wind's clock restarts in whole µs, and the
last run's wind force does not reach the next run's first sensor sample."""

from __future__ import annotations

from quadpath_interfaces.airframe import load_airframe
from sitl.simulation import InitialState, Simulation
from sitl.wind import NoWind, PaperWind

HIL_US = 4000
GUST_PERIOD_STEPS = 10_000_000 // HIL_US  # the paper's wind is redrawn every 10 s (§5.4)
HOVER = InitialState(north=3.0, east=0.0, down=-3.0, yaw=-1.5707963267948966, airborne=True)


def misrounding_start() -> int:
    """A HIL step at which a reset makes float time from it, t(k0 + 2500) − t(k0), fall short of 10 s."""
    return next(k for k in range(1, 100_000)
                if (k + GUST_PERIOD_STEPS) * HIL_US * 1e-6 - k * HIL_US * 1e-6 < 10.0)


def test_the_wind_is_redrawn_exactly_every_period_from_any_reset():
    k0 = misrounding_start()
    sim = Simulation(load_airframe(), NoWind(), hil_period_us=HIL_US)
    sim.hil_step = k0
    wind = PaperWind(1)
    sim.set_wind(wind)
    sim.hil_step = k0 + GUST_PERIOD_STEPS - 1
    assert sim.wind_now()[0] == wind.force(0.0)  # still the first gust, 4 ms before its end
    sim.hil_step = k0 + GUST_PERIOD_STEPS
    assert sim.wind_now()[0] == wind.force(10.0) != wind.force(0.0)  # the second, on the dot


def test_a_reset_clears_the_last_runs_wind_force():
    airframe = load_airframe()
    flown = Simulation(airframe, PaperWind(1), hil_period_us=HIL_US)
    flown.place(HOVER)
    for _ in range(25):  # a tenth of a second in the paper's wind
        flown.advance()
    assert flown.quad.wind_force != (0.0, 0.0, 0.0)
    flown.set_wind(NoWind())
    flown.place(HOVER)
    fresh = Simulation(airframe, NoWind(), hil_period_us=HIL_US)
    fresh.place(HOVER)
    # the first sample after the reset reads what a simulator just started reads
    assert flown.observe().specific_force_frd == fresh.observe().specific_force_frd
    flown.advance()
    fresh.advance()
    assert flown.observe()[1:] == fresh.observe()[1:]  # and the flight goes on the same (time apart)
