"""Telemetry messages, built from the flight controller's state in MAVLink units and frames
(compat facts §3–4: what MAVSDK, QGroundControl and MAVProxy read)."""

from __future__ import annotations

import math

from autopilot.cascade import Horizontal
from autopilot.commander import Commander
from quadpath_interfaces.frames import euler_to_quaternion, flip, flip_euler, flip_xy, flip_yaw, flip_z
from quadpath_interfaces.geodesy import course_over_ground_cdeg
from quadpath_interfaces.mavlink import mavlink
from quadpath_interfaces.px4 import FlightMode

M = mavlink

# SYS_STATUS sensor bits: gyro, accel, mag, absolute pressure, GPS
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
           | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS)
PREARM = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK

NAN4 = [float("nan")] * 4
NAN_COVARIANCE = [float("nan")] + [0.0] * 20
UINT16_MAX = 65535
INT16_MAX = 32767  # BATTERY_STATUS.temperature: unknown
MAVLINK_VERSION = 3  # HEARTBEAT.mavlink_version, as every MAVLink 1/2 sender


def base_mode(commander: Commander) -> int:
    """HEARTBEAT.base_mode as PX4 builds it from its control mode (compat facts §3).  PX4 SITL runs
    with SYS_HITL 0, so HIL_ENABLED stays clear, as it does here."""
    mode = commander.mode
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if commander.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    if mode == FlightMode.POSCTL:  # a manual mode: stick input, attitude control
        base |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    elif mode == FlightMode.OFFBOARD:  # not an auto mode; attitude control unless thrust/torque is direct
        if not commander.offboard_direct_actuators:
            base |= M.MAV_MODE_FLAG_STABILIZE_ENABLED
    else:  # AUTO.*
        base |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    return base


def system_status(commander: Commander) -> int:
    """MAV_STATE as PX4: ACTIVE when armed (CRITICAL in a failsafe), STANDBY when disarmed."""
    if commander.armed:
        return M.MAV_STATE_CRITICAL if commander.failsafe else M.MAV_STATE_ACTIVE
    return M.MAV_STATE_STANDBY


def heartbeat(commander: Commander):
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base_mode(commander),
                                       int(commander.mode.value), system_status(commander), MAVLINK_VERSION)


class Telemetry:
    """Builds each streamed message on demand; None when there is nothing true to say yet."""

    def __init__(self, fc):
        self.fc = fc
        self.builders = {
            M.MAVLINK_MSG_ID_HEARTBEAT: lambda: heartbeat(fc.commander),
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position,
            M.MAVLINK_MSG_ID_ODOMETRY: self.odometry,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            M.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self.position_target,
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: self.attitude_target,
            M.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
        }

    def build(self, msg_id: int):
        builder = self.builders.get(msg_id)
        return None if builder is None else builder()

    @property
    def _ms(self) -> int:
        return self.fc.time_us // 1000

    @property
    def _est(self):
        return self.fc.estimate

    def sys_status(self):
        fc = self.fc
        health = SENSORS | (PREARM if fc.prearm_ok() else 0) if fc.estimate is not None else 0
        b = fc.battery
        return M.MAVLink_sys_status_message(SENSORS, SENSORS, health, int(fc.load_percent * 10),
                                            int(b.voltage * 1000), int(b.current * 100), int(b.remaining_percent),
                                            0, 0, 0, 0, 0, 0)

    def extended_sys_state(self):
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, int(self.fc.commander.landed_state))

    def attitude(self):
        e = self._est
        if e is None:
            return None
        s = e.state
        roll, pitch, yaw = flip_euler(s.phi, s.theta, s.psi)
        return M.MAVLink_attitude_message(self._ms, roll, pitch, yaw, *flip(s.p, s.q, s.r))

    def attitude_quaternion(self):
        e = self._est
        if e is None:
            return None
        s = e.state
        return M.MAVLink_attitude_quaternion_message(self._ms, *e.quaternion, *flip(s.p, s.q, s.r), [0.0] * 4)

    def local_position(self):
        e = self._est
        if e is None:
            return None
        s = e.state
        return M.MAVLink_local_position_ned_message(self._ms, *flip(s.x, s.y, s.z), *e.velocity_ned)

    def global_position(self):
        e = self._est
        if e is None:
            return None
        s = e.state
        lat, lon, alt = self.fc.home.to_global(*flip(s.x, s.y, s.z))
        vn, ve, vd = e.velocity_ned
        hdg = int(round(math.degrees(flip_yaw(s.psi)) * 100.0)) % 36000
        return M.MAVLink_global_position_int_message(self._ms, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                                     int(round(alt * 1000)), int(round(s.z * 1000)),
                                                     int(round(vn * 100)), int(round(ve * 100)),
                                                     int(round(vd * 100)), hdg)

    def odometry(self):
        e = self._est
        if e is None:
            return None
        s = e.state
        return M.MAVLink_odometry_message(self.fc.time_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD,
                                          *flip(s.x, s.y, s.z), list(e.quaternion), *flip(s.u, s.v, s.w),
                                          *flip(s.p, s.q, s.r), NAN_COVARIANCE, NAN_COVARIANCE, 0,
                                          M.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)

    def gps_raw(self):
        e = self._est
        if e is None:
            return None
        s = e.state
        lat, lon, alt = self.fc.home.to_global(*flip(s.x, s.y, s.z))
        vn, ve, _ = e.velocity_ned
        return M.MAVLink_gps_raw_int_message(self.fc.time_us, M.GPS_FIX_TYPE_3D_FIX, int(round(lat * 1e7)),
                                             int(round(lon * 1e7)), int(round(alt * 1000)), 80, 120,
                                             int(round(math.hypot(vn, ve) * 100)), course_over_ground_cdeg(vn, ve),
                                             12)

    def home_position(self):
        home = self.fc.home
        return M.MAVLink_home_position_message(int(round(home.lat_deg * 1e7)), int(round(home.lon_deg * 1e7)),
                                               int(round(home.alt_m * 1000)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                               0.0, 0.0, 0.0, self.fc.time_us)

    def battery_status(self):
        b = self.fc.battery
        cells = [int(b.voltage / b.cells * 1000)] * b.cells + [UINT16_MAX] * (10 - b.cells)
        return M.MAVLink_battery_status_message(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, INT16_MAX,
                                                cells, int(b.current * 100), int(b.consumed_mah), -1,
                                                int(b.remaining_percent))

    def vfr_hud(self):
        e = self._est
        if e is None:
            return None
        s = e.state
        vn, ve, vd = e.velocity_ned
        _, _, alt = self.fc.home.to_global(*flip(s.x, s.y, s.z))
        hdg = int(round(math.degrees(flip_yaw(s.psi)))) % 360
        throttle = int(round(sum(self.fc.motor_percent) / 4.0))
        return M.MAVLink_vfr_hud_message(0.0, math.hypot(vn, ve), hdg, throttle, alt, flip_z(vd))

    def position_target(self):
        """The cascade's current target: position + yaw (type_mask 2552) or velocity + altitude + yaw (2531)."""
        tgt = self.fc.cascade_target
        if tgt is None:
            return None
        if tgt.horizontal == Horizontal.POSITION:
            mask, x, y, vx, vy = 2552, tgt.hx, tgt.hy, 0.0, 0.0
        else:
            mask, x, y, vx, vy = 2531, 0.0, 0.0, tgt.hx, tgt.hy
        frame = M.MAV_FRAME_BODY_NED if tgt.horizontal == Horizontal.VELOCITY_BODY else M.MAV_FRAME_LOCAL_NED
        return M.MAVLink_position_target_local_ned_message(self._ms, frame, mask, *flip(x, y, tgt.z),
                                                           *flip_xy(vx, vy), 0.0, 0.0, 0.0, 0.0,
                                                           flip_yaw(tgt.yaw), 0.0)

    def attitude_target(self):
        last = self.fc.cascade.last
        if not last:
            return None
        q = euler_to_quaternion(*flip_euler(last["phi_cmd"], last["theta_cmd"], last["yaw_ref"]))
        return M.MAVLink_attitude_target_message(self._ms, 0b111, list(q), 0.0, 0.0, 0.0,
                                                 min(max(last["u_z"] / 100.0, 0.0), 1.0))

    def mission_current(self):
        mission, mode = self.fc.mission, self.fc.commander.mode
        total = len(mission.items)
        if total == 0:
            state = M.MISSION_STATE_NO_MISSION
        elif mission.finished:
            state = M.MISSION_STATE_COMPLETE
        elif mode == FlightMode.MISSION:
            state = M.MISSION_STATE_ACTIVE
        else:
            state = M.MISSION_STATE_PAUSED if mission.current_seq > 0 else M.MISSION_STATE_NOT_STARTED
        seq = min(mission.current_seq, max(total - 1, 0))
        return M.MAVLink_mission_current_message(seq, total, state, 0)

    def autopilot_version(self):
        return self.fc.autopilot_version()

    def system_time(self):
        return M.MAVLink_system_time_message(0, self._ms)
