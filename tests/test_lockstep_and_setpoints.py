"""The lockstep client's batches (DESIGN §5) and the decoding of offboard setpoints (DESIGN §6)."""

import math
from types import SimpleNamespace

import pytest

from autopilot.lockstep import LockstepClient
from autopilot.setpoints import SetpointRejected, decode_actuator_target, decode_position_target
from quadpath_interfaces.actuator_controls import from_controls, to_controls
from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.mavlink import mavlink as M
from quadpath_interfaces.records import ThrustTorque

AF = load_airframe()


def setpoint_msg(stamp_ms, frame=M.MAV_FRAME_BODY_NED, mask=2531, x=0.0, y=0.0, z=-3.0, vx=0.5, vy=0.0, vz=0.0,
                 yaw=0.0, yaw_rate=0.0):
    return M.MAVLink_set_position_target_local_ned_message(stamp_ms, 1, 1, frame, mask, x, y, z, vx, vy, vz,
                                                            0, 0, 0, yaw, yaw_rate)


def command_msg(cmd=M.MAV_CMD_COMPONENT_ARM_DISARM):
    return M.MAVLink_command_long_message(1, 1, cmd, 0, 1, 0, 0, 0, 0, 0, 0)


def test_a_batch_is_due_at_the_sample_plus_latency():
    c = LockstepClient(("127.0.0.1", 1), M.MAVLINK_MSG_ID_ODOMETRY, 20000, latency_us=8000)
    c.sample_sent(100_000)
    assert c.waiting_for(108_000) and not c.waiting_for(104_000)  # due at 100 ms + 8 ms
    arm, sp = command_msg(), setpoint_msg(100)
    c.receive(arm)
    assert c.waiting_for(108_000)  # a command alone does not answer
    c.receive(sp)
    assert not c.waiting_for(108_000)
    assert c.due_batches(104_000) == []
    assert c.due_batches(108_000) == [arm, sp]  # in order, commands first
    assert c.answered == 1


def test_an_answer_covers_older_unanswered_samples():
    c = LockstepClient(("127.0.0.1", 1), M.MAVLINK_MSG_ID_ODOMETRY, 4000)
    for t in (0, 4000, 8000):
        c.sample_sent(t)
    c.receive(setpoint_msg(8))
    assert not c.waiting_for(8000)
    assert len(c.due_batches(8000)) == 1


def test_a_stray_answer_waits_for_a_real_sample():
    c = LockstepClient(("127.0.0.1", 1), M.MAVLINK_MSG_ID_ODOMETRY, 4000)
    stray = setpoint_msg(999)
    c.receive(stray)
    assert c.due_batches(10**9) == []
    c.sample_sent(2000_000)
    c.receive(setpoint_msg(2000))
    assert c.due_batches(2000_000)[0] is stray


def test_a_copy_of_an_answer_is_dropped_with_its_batch():
    """A sample sent again makes the client answer it again; whichever copies arrive, one batch flies."""
    c = LockstepClient(("127.0.0.1", 1), M.MAVLINK_MSG_ID_ODOMETRY, 20000)
    sample = object()
    c.sample_sent(100_000, sample)
    assert c.awaited_sample() is sample
    arm, sp = command_msg(), setpoint_msg(100)
    c.receive(arm)
    c.receive(sp)
    assert c.awaited_sample() is None and c.samples == {}
    c.receive(command_msg())  # the copy: its command and its setpoint
    c.receive(setpoint_msg(100))
    assert c.duplicates == 1 and c.answered == 1 and c.pending == []
    c.sample_sent(120_000)
    nxt = setpoint_msg(120)
    c.receive(nxt)
    assert c.due_batches(120_000) == [arm, sp, nxt]  # the copy's command is not applied a second time


def test_body_ned_velocity_altitude_yaw_is_the_followers_setpoint():
    sp = decode_position_target(setpoint_msg(0, yaw=-1.2))
    assert sp.velocity_frame == "body" and sp.velocity_xy == (0.5, -0.0)
    assert sp.altitude == 3.0 and sp.yaw == 1.2  # NED -> paper: z up, yaw negated
    assert sp.position_xy is None and sp.climb_rate is None


def test_local_ned_position_and_velocity_masks():
    pos = decode_position_target(setpoint_msg(0, frame=M.MAV_FRAME_LOCAL_NED, mask=2552, x=1.0, y=2.0, z=-4.0))
    assert pos.position_xy == (1.0, -2.0) and pos.altitude == 4.0 and pos.velocity_xy is None
    vel = decode_position_target(setpoint_msg(0, frame=M.MAV_FRAME_LOCAL_NED, mask=2503, vx=1.0, vy=2.0, vz=0.5))
    assert vel.velocity_frame == "world" and vel.velocity_xy == (1.0, -2.0) and vel.climb_rate == -0.5
    assert vel.altitude is None
    rate = decode_position_target(setpoint_msg(0, mask=1479, vx=1.0, yaw_rate=0.3))  # MAVSDK velocity_body
    assert rate.yaw is None and rate.yaw_rate == -0.3


@pytest.mark.parametrize("kwargs, why", [
    ({"frame": M.MAV_FRAME_GLOBAL_INT}, "frame"),
    ({"mask": 0b110000111000 & ~64}, "acceleration"),
    ({"vx": float("inf")}, "infinite"),
    ({"vx": 300.0}, "out of range"),
    ({"mask": 0b111111111111 & ~512}, "nothing"),
    ({"mask": 2531 | 16}, "together"),
])
def test_bad_setpoints_are_refused(kwargs, why):
    with pytest.raises(SetpointRejected, match=why):
        decode_position_target(setpoint_msg(0, **kwargs))


def test_nan_components_count_as_ignored():
    sp = decode_position_target(setpoint_msg(0, z=float("nan")))
    assert sp.altitude is None and sp.velocity_xy == (0.5, -0.0)


def test_actuator_controls_round_trip_and_normalisation():
    tt = ThrustTorque(AF.weight, 0.1, -0.2, 0.05)
    controls = to_controls(tt, AF)
    assert controls[3] == pytest.approx(AF.weight / AF.max_thrust)  # 10.04 / 48.53
    assert controls[0] == pytest.approx(0.1 / 2.69726, rel=1e-4)
    assert controls[1] == pytest.approx(0.2 / 2.69726, rel=1e-4)  # paper +θ is FRD −pitch
    assert from_controls(controls, AF) == pytest.approx(tt)
    msg = SimpleNamespace(group_mlx=0, controls=[float("nan"), 0.0, 0.0, 0.5, 0, 0, 0, 0])
    assert decode_actuator_target(msg, AF).tau_phi == 0.0  # NaN means 0, as MAVSDK sends it
    with pytest.raises(SetpointRejected):
        decode_actuator_target(SimpleNamespace(group_mlx=1, controls=[0.0] * 8), AF)
    assert math.isclose(decode_actuator_target(msg, AF).thrust, 0.5 * AF.max_thrust)
