"""A real SDK, unchanged: MAVSDK-Python's classic asyncio API (``from mavsdk import System``, the
``mavsdk`` 3.x wheel, which bundles ``mavsdk_server``) flies the stack `quadpath up` starts: connect
on udpin, health all ok, arm, take off, offboard velocity NED, land, disarm, all in real time.

Every await is bounded (asyncio.wait_for); mavsdk_server is stopped by PID and the stack by its
context manager whatever happens."""

from __future__ import annotations

import asyncio
import math
import warnings

import pytest

from tests.mavlink_gcs import autopilot_log_clean
from tools.launch import Stack, free_port

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)  # mavsdk 3.17 says the gRPC API moves to mavsdk-grpc
    from mavsdk import System
    from mavsdk.offboard import VelocityNedYaw

pytestmark = [pytest.mark.integration,
              pytest.mark.filterwarnings("ignore::DeprecationWarning:mavsdk.system")]  # its importlib use

SPEED = 2.0  # MAVSDK's timeouts are wall time (3 s heartbeat, 0.5 s commands): stay near real time
STEP_S = 30.0  # wall bound of any one step
TAKEOFF_ALT_M = 3.0
OFFBOARD_S = 3.0  # wall s of 1 m/s north


async def first(stream, condition, what: str):
    """The first item of an async telemetry stream that meets ``condition``, within STEP_S."""
    async def scan():
        async for item in stream:
            if condition(item):
                return item
    try:
        return await asyncio.wait_for(scan(), STEP_S)
    except asyncio.TimeoutError:
        raise AssertionError(f"timed out waiting for {what}") from None


async def fly(drone: System, api_port: int) -> dict:
    await asyncio.wait_for(drone.connect(system_address=f"udpin://127.0.0.1:{api_port}"), STEP_S)
    await first(drone.core.connection_state(), lambda s: s.is_connected, "connection")
    health = await first(drone.telemetry.health(), lambda h: h.is_global_position_ok and h.is_home_position_ok
                         and h.is_local_position_ok and h.is_armable, "health all ok")
    info = {"health": health}
    await first(drone.telemetry.health_all_ok(), lambda ok: ok, "health_all_ok")  # gyro ... home, as MAVSDK sums it
    await asyncio.wait_for(drone.action.set_takeoff_altitude(TAKEOFF_ALT_M), STEP_S)  # PARAM_SET MIS_TAKEOFF_ALT
    info["takeoff_altitude"] = await asyncio.wait_for(drone.action.get_takeoff_altitude(), STEP_S)
    await asyncio.wait_for(drone.action.arm(), STEP_S)
    await asyncio.wait_for(drone.action.takeoff(), STEP_S)
    await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > TAKEOFF_ALT_M - 0.3, "take-off")
    info["in_air"] = await first(drone.telemetry.in_air(), lambda a: True, "in_air")

    start = await first(drone.telemetry.position_velocity_ned(), lambda pv: True, "position")
    await asyncio.wait_for(drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0)), STEP_S)
    await asyncio.wait_for(drone.offboard.start(), STEP_S)
    info["offboard_mode"] = str(await first(drone.telemetry.flight_mode(), lambda m: True, "flight mode"))
    await asyncio.wait_for(drone.offboard.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0)), STEP_S)
    await asyncio.sleep(OFFBOARD_S)
    moved = await first(drone.telemetry.position_velocity_ned(), lambda pv: True, "position")
    info["north_m"] = moved.position.north_m - start.position.north_m
    info["east_m"] = moved.position.east_m - start.position.east_m
    info["north_speed"] = moved.velocity.north_m_s
    await asyncio.wait_for(drone.offboard.stop(), STEP_S)

    await asyncio.wait_for(drone.action.land(), STEP_S)
    await first(drone.telemetry.in_air(), lambda a: not a, "landing")
    await first(drone.telemetry.armed(), lambda a: not a, "auto-disarm")
    return info


def test_mavsdk_flies_the_stack(run_dir):
    grpc_port = free_port()
    with Stack(run_dir) as stack:
        stack.start_sitl("--realtime", "--speed", str(SPEED))
        stack.start_autopilot("--tlog", str(run_dir / "gcs.tlog"))
        drone = System(port=grpc_port)  # the library starts its bundled mavsdk_server on connect
        try:
            info = asyncio.run(asyncio.wait_for(fly(drone, stack.ports.api_remote), 8 * STEP_S))
        finally:
            server = drone._server_process  # MAVSDK keeps the Popen of the server it started
            if server is not None:
                server.kill()
                server.wait(10)
    assert info["takeoff_altitude"] == pytest.approx(TAKEOFF_ALT_M)
    assert info["in_air"] is True
    assert info["offboard_mode"] == "OFFBOARD"
    # OFFBOARD_S wall s of 1 m/s: at most SPEED × OFFBOARD_S simulated metres; how much of that a busy machine
    # flies is the wall clock's business, not a behaviour (it moved north under offboard velocity control)
    assert 0.5 < info["north_m"] < 1.2 * SPEED * OFFBOARD_S
    assert abs(info["east_m"]) < 0.3 and math.isclose(info["north_speed"], 1.0, abs_tol=0.2)
    assert autopilot_log_clean(stack)
