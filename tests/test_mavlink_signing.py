"""MAVLink 2 signing end to end, against the real programs, with pymavlink's own signing
(``mavutil`` ``setup_signing``) as a ground station uses it: a signed stack obeys only its key
(signed commands, setpoints and PARAM_SETs act; unsigned or wrongly signed ones are ignored,
counted and told once; a replayed frame is refused; HEARTBEAT is welcome unsigned), SETUP_SIGNING's
rules (refused while armed, a signed change, disabling with zeros, trust on first use), the key
file kept at exit, and MAVSDK (which does not sign) refused cleanly, then welcome without a key.
A lockstep flight that signs flies exactly as one that does not: tests/test_fly_geometric.py.

The rules share one real-time stack, in the order a vehicle's life would take them: start-up is
what costs wall time."""

from __future__ import annotations

import asyncio
import json
import warnings

import pytest

from quadpath_interfaces import signing as S
from quadpath_interfaces.mavlink import mavlink as M
from quadpath_interfaces.px4 import FlightMode
from quadpath_interfaces.signing import SigningKey
from tests.mavlink_gcs import Gcs, autopilot_log_clean, realtime_stack
from tools.launch import free_port

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)  # mavsdk 3.17 says the gRPC API moves to mavsdk-grpc
    from mavsdk import System
    from mavsdk.action import ActionError

pytestmark = [pytest.mark.integration,
              pytest.mark.filterwarnings("ignore::DeprecationWarning:mavsdk.system")]  # its importlib use

REFUSED_WALL_S = 0.75  # wall s to wait for an answer that must not come (a real answer takes milliseconds)
GCS_LINK_ID = 2  # the ground station's own link id in its signatures
MAVSDK_SPEED = 2.0  # MAVSDK's timeouts are wall time (tests/test_mavsdk.py)
MAVSDK_STEP_S = 30.0  # wall bound of any one MAVSDK step
MASK_POSITION_YAW = 2552  # position and yaw (PX4 type_mask, as guidance.offboard)


def sign(gcs: Gcs, key: SigningKey | None) -> None:
    if key is None:
        gcs.conn.disable_signing()
    else:
        S.setup_pymavlink_signing(gcs.conn, key, GCS_LINK_ID)


def signer(key: SigningKey) -> M.MAVLink:
    """pymavlink signing state with ``key``, to pack a frame that a station with another key sends."""
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.link_id = key.secret, True, GCS_LINK_ID + 1
    mav.signing.timestamp = S.timestamp_now()
    return mav


def refused(gcs: Gcs, command: int, *params: float) -> bool:
    return gcs.command(command, *params, wall_s=REFUSED_WALL_S) is None


def accepted(gcs: Gcs, command: int, *params: float) -> bool:
    return gcs.result(command, *params) == M.MAV_RESULT_ACCEPTED


def param(gcs: Gcs, name: str, wall_s: float = 2.0) -> float | None:
    gcs.drain()
    gcs.mav.param_request_read_send(1, 1, name.encode(), -1)
    msg = gcs.wait_message("PARAM_VALUE", lambda m: m.param_id == name, wall_s=wall_s)
    return None if msg is None else msg.param_value


def set_param(gcs: Gcs, name: str, value: float) -> None:
    gcs.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)


def setpoints(gcs: Gcs, count: int = 3) -> None:
    for _ in range(count):
        gcs.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, MASK_POSITION_YAW,
                                                   0, 0, -2, 0, 0, 0, 0, 0, 0, 0, 0)


def setup_signing(gcs: Gcs, key: SigningKey) -> None:
    gcs.mav.setup_signing_send(1, 1, list(key.secret), key.timestamp)
    gcs.pump(0.3)


def raw_ack(gcs: Gcs, frame: bytes, command: int):
    """Write a frame as it is (a replay is the same bytes twice); the ACK for ``command``, or None."""
    gcs.drain()
    gcs.acks.clear()
    gcs.conn.write(frame)
    msg = gcs.wait_message("COMMAND_ACK", lambda m: m.command == command, wall_s=REFUSED_WALL_S)
    return msg


def test_a_signed_stack_obeys_its_key_and_setup_signing_rules(run_dir):
    key_file, summary = run_dir / "vehicle.key", run_dir / "autopilot.json"
    key, wrong, rotated, trusted = (SigningKey.generate() for _ in range(4))
    S.write_key(key_file, key)
    extra_bind, extra_remote = free_port(), free_port()
    with realtime_stack(run_dir, "--signing-key", str(key_file), "--summary", str(summary),
                        "--endpoint", f"{extra_bind}:{extra_remote}") as (stack, gcs):
        # the Gcs connected unsigned: the autopilot took its HEARTBEAT; now everything else is refused
        assert refused(gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        set_param(gcs, "MIS_TAKEOFF_ALT", 4.0)
        setpoints(gcs)
        told = "Signing: gcs refused unsigned msg 76"  # COMMAND_LONG, told once
        assert told in gcs.texts or gcs.wait_message("STATUSTEXT", lambda m: m.text == told), gcs.texts
        second = Gcs(extra_remote)  # a second station, unsigned, on an extra endpoint: heartbeats only get in
        try:
            second.connect()
            second.heartbeat()
            second.heartbeat()
            assert refused(second, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        finally:
            second.close()

        sign(gcs, wrong)  # signed, with the wrong key
        assert refused(gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        set_param(gcs, "MIS_TAKEOFF_ALT", 4.0)
        setpoints(gcs)
        sign(gcs, key)
        assert gcs.result(M.MAV_CMD_DO_SET_MODE, 1, FlightMode.OFFBOARD.main, FlightMode.OFFBOARD.sub) \
            == M.MAV_RESULT_DENIED  # none of those setpoints counted
        assert param(gcs, "MIS_TAKEOFF_ALT") == pytest.approx(2.5)  # nor the PARAM_SETs
        assert gcs.texts.count(told) == 1

        # signed with the key: setpoints, parameters and commands act
        setpoints(gcs)
        assert accepted(gcs, M.MAV_CMD_DO_SET_MODE, 1, FlightMode.OFFBOARD.main, FlightMode.OFFBOARD.sub)
        assert accepted(gcs, M.MAV_CMD_DO_SET_MODE, 1, FlightMode.POSCTL.main, FlightMode.POSCTL.sub)
        set_param(gcs, "MIS_TAKEOFF_ALT", 3.0)
        assert param(gcs, "MIS_TAKEOFF_ALT") == pytest.approx(3.0)

        # a replayed signed frame is refused
        request = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                                 M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        frame = request.pack(gcs.mav)
        assert raw_ack(gcs, frame, M.MAV_CMD_REQUEST_MESSAGE) is not None
        assert raw_ack(gcs, frame, M.MAV_CMD_REQUEST_MESSAGE) is None

        # SETUP_SIGNING is refused while armed, even signed
        assert accepted(gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        setup_signing(gcs, rotated)
        assert "Signing: SETUP_SIGNING refused while armed" in gcs.texts
        assert accepted(gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 0)  # the old key still rules
        assert S.read_key(key_file).secret == key.secret

        # disarmed, a signed change takes: the new key rules, the old one is refused
        setup_signing(gcs, rotated)
        assert raw_ack(gcs, request.pack(signer(key)), M.MAV_CMD_REQUEST_MESSAGE) is None
        sign(gcs, rotated)
        assert accepted(gcs, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert S.read_key(key_file).secret == rotated.secret  # (its STATUSTEXT went out signed with the new key)
        assert "Signing: key changed" in stack.processes["autopilot"].log_path.read_text()
        assert "Signing: gcs refused badly signed msg 76" in stack.processes["autopilot"].log_path.read_text()

        # an all-zero key, signed, disables signing: unsigned commands act again
        setup_signing(gcs, S.DISABLED)
        sign(gcs, None)
        assert accepted(gcs, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert key_file.read_bytes() == bytes(40)

        # with no key, the first one may come unsigned (trust on first use)
        setup_signing(gcs, trusted)
        assert refused(gcs, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        sign(gcs, trusted)
        assert accepted(gcs, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        before_exit = S.timestamp_now()
        stack.stop("autopilot")
        assert autopilot_log_clean(stack)
    links = json.loads(summary.read_text())["links"]
    assert links["gcs"]["signing_rejected"]["unsigned"] >= 5  # ARM, PARAM_SET, 3 setpoints, ...
    assert links["gcs"]["signing_rejected"]["bad_signature"] >= 6  # the wrong key's and the old key's
    assert links["gcs"]["signing_rejected"]["replay"] == 1
    assert links["extra0"]["rx"] == 3 and links["extra0"]["signing_rejected"]["unsigned"] == 1
    kept = S.read_key(key_file)
    assert kept.secret == trusted.secret and kept.timestamp >= before_exit  # the clock, kept at exit


async def _arm(drone, timeout_s: float) -> str | None:
    """None if MAVSDK's arm succeeded, else its error's text."""
    try:
        await asyncio.wait_for(drone.action.arm(), timeout_s)
    except (ActionError, asyncio.TimeoutError) as exc:
        return str(exc) or type(exc).__name__
    return None


async def _mavsdk_refused_then_welcome(drone, api_port: int, gcs: Gcs) -> dict:
    await asyncio.wait_for(drone.connect(system_address=f"udpin://127.0.0.1:{api_port}"), MAVSDK_STEP_S)
    async for state in drone.core.connection_state():  # it hears the vehicle: HEARTBEAT goes unsigned
        if state.is_connected:
            break
    out = {"signed_arm_error": await _arm(drone, MAVSDK_STEP_S)}
    setup_signing(gcs, S.DISABLED)  # the ground station, signed, turns signing off
    sign(gcs, None)
    out["unsigned_arm_error"] = await _arm(drone, MAVSDK_STEP_S)
    await asyncio.wait_for(drone.action.disarm(), MAVSDK_STEP_S)
    return out


def test_mavsdk_is_refused_cleanly_on_a_signed_stack_and_welcome_without_a_key(run_dir):
    key_file = run_dir / "vehicle.key"
    key = SigningKey.generate()
    S.write_key(key_file, key)
    grpc_port = free_port()
    with realtime_stack(run_dir, "--signing-key", str(key_file), speed=MAVSDK_SPEED) as (stack, gcs):
        sign(gcs, key)
        drone = System(port=grpc_port)
        try:
            out = asyncio.run(asyncio.wait_for(_mavsdk_refused_then_welcome(drone, stack.ports.api_remote, gcs),
                                               4 * MAVSDK_STEP_S))
        finally:
            server = drone._server_process  # MAVSDK keeps the Popen of the server it started
            if server is not None:
                server.kill()
                server.wait(10)
        log = stack.processes["autopilot"].log_path.read_text()
        assert autopilot_log_clean(stack)
    assert out["signed_arm_error"] is not None  # MAVSDK's arm timed out: the vehicle never heard it
    assert "Signing: api refused unsigned msg 76" in log and "Armed" not in log.split("Signing: disabled")[0]
    assert out["unsigned_arm_error"] is None, out
