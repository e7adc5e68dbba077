"""The wind models' spellings, the drag law that turns a velocity wind into a force (hand-derived
numbers for the table5 airframe), and the truth log's air-velocity columns — no processes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.truth import AIR_VELOCITY_COLUMNS, COLUMNS, TruthLog, decode_truth_batch
from sitl.simulation import InitialState, Simulation
from sitl.truth import TruthRecorder
from sitl.wind import ConstantWind, DrydenWind, NoWind, PaperWind, make_wind
from sitl.wind.dryden import LIGHT_W20_MPS
from tools.flight import FlightConfig, fly

AF = load_airframe("table5")  # air drag: linear (0.205, 0.205, 0.399) N/(m/s), quadratic (0.005, 0.005, 0.01)


def hovering_sim(wind, down=-2.0, yaw_deg=0.0) -> Simulation:
    sim = Simulation(AF, wind)
    sim.place(InitialState(0.0, 0.0, down, math.radians(yaw_deg), airborne=True))
    return sim


def test_spellings_name_the_models_and_bad_ones_say_what_is_allowed():
    assert isinstance(make_wind("none"), NoWind) and isinstance(make_wind("paper", 3), PaperWind)
    assert make_wind("constant:3,-1").velocity == (3.0, -1.0, 0.0)
    assert make_wind("constant:3,-1,0.5").velocity == (3.0, -1.0, 0.5)
    light = make_wind("dryden", 4)
    assert isinstance(light, DrydenWind) and light.w20 == LIGHT_W20_MPS and light.seed == 4
    assert (make_wind("dryden:5").w20, make_wind("dryden:5,270").heading_deg) == (5.0, 270.0)
    for bad in ("gale", "constant:1", "constant:a,b", "dryden:-1", "dryden:1,2,3", "none:1", ""):
        with pytest.raises(ValueError, match="wind"):
            make_wind(bad)
    assert make_wind("none").describe() == {"model": "none"}  # unchanged: the default header's bytes
    d = make_wind("dryden:5,90", 7).describe()
    assert (d["model"], d["seed"], d["w20_mps"], d["heading_deg"]) == ("dryden", 7, 5.0, 90.0)
    assert d["spec"] == "dryden:5.0,90.0"
    assert make_wind(d["spec"], 7).describe() == d  # the description's spelling makes the same model


def test_a_steady_wind_on_the_hovering_vehicle_is_the_drag_law():
    # 5 m/s from the south (toward north): 0.205·5 + 0.005·5² = 1.15 N toward north, whatever the yaw
    # (x and y have the same coefficients), and the air's velocity as given
    for yaw in (0.0, 30.0, -135.0):
        force, air = hovering_sim(ConstantWind(5.0, 0.0), yaw_deg=yaw).wind_now()
        assert force == pytest.approx((1.15, 0.0, 0.0), abs=1e-12) and air == (5.0, 0.0, 0.0)
    # an updraft of 2 m/s (down = −2): (0.399 + 0.01·2)·2 = 0.838 N up
    force, _ = hovering_sim(ConstantWind(0.0, 0.0, -2.0)).wind_now()
    assert force == pytest.approx((0.0, 0.0, -0.838), abs=1e-12)
    # 3 east, 4 north: |v| = 5, each component (0.205 + 0.005·5) v_i = 0.23 v_i
    force, _ = hovering_sim(ConstantWind(4.0, 3.0)).wind_now()
    assert force == pytest.approx((0.92, 0.69, 0.0), abs=1e-12)


def test_the_vehicles_own_motion_through_still_air_is_braked():
    sim = hovering_sim(ConstantWind(0.0, 0.0))
    sim.quad.place(x=0.0, y=0.0, z=2.0, velocity_body=(2.0, 0.0, 0.0))  # 2 m/s forward = north
    sim.set_wind(sim.wind)
    force, _ = sim.wind_now()
    assert force == pytest.approx((-(0.205 * 2.0 + 0.005 * 4.0), 0.0, 0.0), abs=1e-12)  # −0.43 N
    # flying with a 2 m/s tail wind: no air-relative motion, no force
    sim.set_wind(ConstantWind(2.0, 0.0))
    assert sim.wind_now()[0] == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_force_winds_keep_their_rows_and_velocity_winds_append_the_air():
    assert len(hovering_sim(NoWind()).truth_row()) == len(COLUMNS)
    paper = hovering_sim(PaperWind(3))
    row = paper.truth_row()
    assert len(row) == len(COLUMNS) and row[24:27] == PaperWind(3).force(0.0)
    row = hovering_sim(ConstantWind(5.0, 0.0)).truth_row()
    assert len(row) == len(COLUMNS) + 3
    assert row[24:27] == pytest.approx((1.15, 0.0, 0.0)) and row[-3:] == (5.0, 0.0, 0.0)


def drag_from_rows(rows: np.ndarray, columns) -> np.ndarray:
    """The wind force (N, NED) the airframe's drag law gives for logged rows, recomputed here from
    the log's own attitude, velocity and air velocity (FRD body axes, R = Rz(ψ) Ry(θ) Rx(φ))."""
    col = {name: i for i, name in enumerate(columns)}
    phi, theta, psi = (rows[:, col[n]] for n in ("roll", "pitch", "yaw"))
    cf, sf, ct, st, cs, ss = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    r = np.stack([np.stack([cs * ct, cs * st * sf - ss * cf, cs * st * cf + ss * sf], -1),
                  np.stack([ss * ct, ss * st * sf + cs * cf, ss * st * cf - cs * sf], -1),
                  np.stack([-st, ct * sf, ct * cf], -1)], -2)  # body -> NED, one per row
    rel = rows[:, [col["air_n"], col["air_e"], col["air_d"]]] - rows[:, [col["vn"], col["ve"], col["vd"]]]
    body = np.einsum("kji,kj->ki", r, rel)  # Rᵀ rel
    speed = np.linalg.norm(body, axis=1, keepdims=True)
    drag = (np.array(AF.air_drag_linear) + np.array(AF.air_drag_quadratic) * speed) * body
    return np.einsum("kij,kj->ki", r, drag)


def test_a_dryden_run_is_a_function_of_its_seed_and_the_force_follows_the_air():
    columns = (*COLUMNS, *AIR_VELOCITY_COLUMNS)

    def run(seed):
        sim = hovering_sim(make_wind("dryden:5", seed))
        sim.apply_actuators([AF.hover_percent / 100.0] * 4, armed=True)
        rows = []
        for _ in range(300):
            rows.append(sim.truth_row())
            sim.advance()
        return rows

    a = run(3)
    assert a == run(3) and a != run(4)
    rows = np.array(a)
    assert len({tuple(r[-3:]) for r in a}) == len(a)  # a new air sample every HIL step
    forces = rows[:, [columns.index(n) for n in ("wind_n", "wind_e", "wind_d")]]
    assert forces == pytest.approx(drag_from_rows(rows, columns), abs=1e-12)
    # the 10 ft air: the log-profile mean 0.85834 · 5 = 4.29 m/s toward north-east (45°); the gusts
    # (σ ≈ 1 m/s horizontally) barely move in 1.2 s (τ_u = L_u/V ≈ 5 s), so the air stays north-east
    assert np.all(rows[:, -3] > 0.0) and np.all(rows[:, -2] > 0.0)
    assert np.hypot(rows[:, -3], rows[:, -2]).mean() == pytest.approx(0.85834 * 5.0, abs=4.0 * 0.98)


@pytest.mark.integration
def test_a_short_flight_in_dryden_turbulence_logs_the_air_and_names_the_model(run_dir):
    m = fly(FlightConfig(follower="nlgl", laps=0.1, start="hover", finish="hover", wind="dryden:5", seed=3), run_dir)
    assert m["completed"], m.get("failure")
    assert m["wind"]["model"] == "dryden" and m["wind"]["w20_mps"] == 5.0 and m["wind"]["seed"] == 3
    truth = TruthLog.read(run_dir / "truth.bin")
    assert truth.header["columns"] == [*COLUMNS, *AIR_VELOCITY_COLUMNS]
    forces = truth.columns("wind_n", "wind_e", "wind_d")
    airborne = truth["on_ground"] == 0.0
    assert forces[airborne] == pytest.approx(drag_from_rows(truth.data[airborne], truth.header["columns"]), abs=1e-9)
    # light wind on a 1 kg quad: about 1 N toward north-east, and it varies (turbulence)
    horizontal = np.hypot(forces[airborne, 0], forces[airborne, 1])
    assert 0.3 < horizontal.mean() < 2.0 and horizontal.std() > 0.02
    assert m["mean_distance_m"] < 0.5  # the follower still follows


def test_the_log_lists_the_air_columns_and_the_stream_keeps_its_layout(tmp_path):
    class Publisher:
        def __init__(self):
            self.payloads = []

        def put(self, payload):
            self.payloads.append(payload)

    class Session:
        def __init__(self):
            self.publisher = Publisher()

        def declare_publisher(self, _key):
            return self.publisher

    session = Session()
    rec = TruthRecorder(tmp_path / "a.bin", {"wind": {"model": "constant"}}, session,
                        extra_columns=AIR_VELOCITY_COLUMNS)
    rows = [(0.004 * i, *(float(c) for c in range(1, len(COLUMNS))), 5.0, -1.0, 0.25) for i in range(4)]
    for row in rows:
        rec.record(row)
    rec.record(rows[0][:len(COLUMNS)])  # the wind turned into a force wind within the log: NaN air
    rec.close()
    log = TruthLog.read(tmp_path / "a.bin")
    assert log.header["columns"] == [*COLUMNS, *AIR_VELOCITY_COLUMNS] and log.has("air_n")
    assert list(log["air_e"][:4]) == [-1.0] * 4 and math.isnan(log["air_d"][4])
    assert log["wind_n"][0] == 24.0 and log["on_ground"][0] == 28.0  # the old columns where they were
    streamed = np.concatenate([decode_truth_batch(p) for p in session.publisher.payloads])
    assert streamed.shape == (5, len(COLUMNS))
    # a force wind's log is exactly COLUMNS wide
    plain = TruthRecorder(tmp_path / "b.bin", {"wind": {"model": "none"}})
    plain.record(rows[0][:len(COLUMNS)])
    plain.close()
    assert TruthLog.read(tmp_path / "b.bin").header["columns"] == list(COLUMNS)
    assert not TruthLog.read(tmp_path / "b.bin").has("air_n")


def test_the_zenoh_wind_and_reset_ops_take_the_same_spellings(tmp_path):
    """sitl.control_plane's ``wind`` and ``reset`` ops (answered from the simulator's loop; here called
    directly on a simulator and recorder, no session): the new models by name and seed, the reset's
    new log with the air columns and the wind named in its header, a bad spelling refused."""
    from types import SimpleNamespace

    from quadpath_interfaces.geodesy import Home
    from sitl.control_plane import ControlPlane
    from sitl.sensors import SensorSuite

    sim = hovering_sim(NoWind())
    server = SimpleNamespace(sim=sim, recorder=TruthRecorder(None, {"wind": NoWind().describe()}), paused=False,
                             finished=False, pause_at=None, sensors=SensorSuite(Home()))
    plane = object.__new__(ControlPlane)  # the ops need no session
    answer = plane.handle(server, "wind", {"model": "dryden:5", "seed": 3})
    assert isinstance(sim.wind, DrydenWind) and (sim.wind.w20, sim.wind.seed) == (5.0, 3)
    assert answer["wind"]["model"] == "dryden"
    with pytest.raises(ValueError, match="bad wind"):
        plane.handle(server, "wind", {"model": "hurricane"})
    log_path = tmp_path / "run.bin"
    plane.handle(server, "reset", {"position_ned": [0, 0, -3], "airborne": True, "log": str(log_path),
                                   "wind": {"model": "constant:2,1", "seed": 0}})
    server.recorder.record(sim.truth_row())
    server.recorder.close()
    log = TruthLog.read(log_path)
    assert log.header["wind"]["model"] == "constant" and log.header["columns"][-3:] == list(AIR_VELOCITY_COLUMNS)
    assert (log["air_n"][0], log["air_e"][0]) == (2.0, 1.0)


def test_the_leaderboard_flies_its_wind_runs_in_the_wind_it_is_given():
    from tools.experiments.leaderboard import Condition

    paper = Condition.all((1, 2))
    assert [c.wind for c in paper] == [None, {"model": "paper", "seed": 1}, {"model": "paper", "seed": 2}]
    assert Condition.all((1,))[1].name == "wind seed 1"  # the paper's wind keeps its condition names
    dryden = Condition.all((3,), "dryden:5")[1]
    assert (dryden.name, dryden.wind, dryden.seed) == ("dryden:5 seed 3", {"model": "dryden:5", "seed": 3}, 3)
