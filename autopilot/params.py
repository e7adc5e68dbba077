"""The autopilot's parameters: one table of typed, bounded values, and the MAVLink parameter protocol.

Controller gains come from a gains file (Table 3 by default) and become ``QP_*`` parameters; flight
and failsafe settings use PX4's names where PX4 has one (MIS_TAKEOFF_ALT, COM_OF_LOSS_T, ...).
Every read, list item and set is answered with PARAM_VALUE, a refused set too (compat facts §6).
Values travel byte-wise (PX4's encoding): an INT32's bytes are copied into the float field.
"""

from __future__ import annotations

import logging
import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

from quadpath_interfaces.mavlink import mavlink

log = logging.getLogger(__name__)

GAINS_FILE = Path(__file__).with_name("gains.toml")

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32
DOES_NOT_EXIST = mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST
READ_ONLY = mavlink.MAV_PARAM_ERROR_READ_ONLY
VALUE_OUT_OF_RANGE = mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
LIST_MIN_INTERVAL_S = 0.2  # wall s: a full list per requester at most this often (a flood must not amplify)


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    kind: int = REAL32  # REAL32 or INT32
    minimum: float = -math.inf
    maximum: float = math.inf
    doc: str = ""
    read_only: bool = False
    allowed: tuple[float, ...] = ()  # an enumeration's values (PX4's), when not every integer in range is one


# (section, key in the gains file) -> parameter name
GAIN_PARAMS = {
    ("velocity", "kp"): "QP_VEL_KP", ("velocity", "kd"): "QP_VEL_KD",
    ("velocity", "tilt_limit_deg"): "QP_TILT_MAX",
    ("position", "kp"): "QP_POS_KP",
    ("roll", "kp"): "QP_ROLL_KP", ("roll", "ki"): "QP_ROLL_KI", ("roll", "kd"): "QP_ROLL_KD",
    ("roll", "integrator_limit"): "QP_ROLL_IMAX",
    ("pitch", "kp"): "QP_PITCH_KP", ("pitch", "ki"): "QP_PITCH_KI", ("pitch", "kd"): "QP_PITCH_KD",
    ("pitch", "integrator_limit"): "QP_PITCH_IMAX",
    ("yaw", "kp"): "QP_YAW_KP", ("yaw", "ki"): "QP_YAW_KI", ("yaw", "kd"): "QP_YAW_KD",
    ("yaw", "integrator_limit"): "QP_YAW_IMAX",
    ("altitude", "kp"): "QP_ALT_KP", ("altitude", "ki"): "QP_ALT_KI", ("altitude", "kd"): "QP_ALT_KD",
    ("altitude", "integrator_limit"): "QP_ALT_IMAX",
}


def flight_params(hover_percent: float, system_id: int) -> list[ParamSpec]:
    """Everything that is not a Table 3 gain."""
    return [
        ParamSpec("QP_HOVER_THR", hover_percent, minimum=0.0, maximum=100.0,
                  doc="altitude feed-forward, % (Quad-Sim's GOffset; from the airframe)"),
        ParamSpec("QP_IDLE_THR", 5.0, minimum=0.0, maximum=30.0, doc="motor command when armed on the ground, %"),
        ParamSpec("MPC_XY_VEL_MAX", 5.0, minimum=0.1, maximum=20.0,
                  doc="limit of the velocity a position error may demand, m/s"),
        ParamSpec("MIS_TAKEOFF_ALT", 2.5, minimum=0.5, maximum=200.0, doc="take-off altitude above home, m"),
        ParamSpec("MPC_TKO_SPEED", 1.0, minimum=0.1, maximum=5.0, doc="climb rate of the take-off ramp, m/s"),
        ParamSpec("MPC_LAND_SPEED", 0.7, minimum=0.1, maximum=3.0, doc="descent rate when landing, m/s"),
        ParamSpec("NAV_ACC_RAD", 0.5, minimum=0.05, maximum=50.0, doc="waypoint acceptance radius, m"),
        ParamSpec("RTL_RETURN_ALT", 30.0, minimum=0.0, maximum=500.0, doc="return altitude above home, m"),
        ParamSpec("COM_OF_LOSS_T", 1.0, minimum=0.1, maximum=60.0,
                  doc="offboard setpoint loss timeout, simulated s"),
        ParamSpec("QP_OFB_HOLD_T", 3.0, minimum=0.0, maximum=600.0,
                  doc="after offboard loss: hold this long (simulated s), then land"),
        *failsafe_params(),
        *estimator_params(),
        ParamSpec("COM_DISARM_LAND", 2.0, minimum=-1.0, maximum=20.0,
                  doc="disarm this long after landing, s (-1: never)"),
        ParamSpec("COM_DISARM_PRFLT", 10.0, minimum=-1.0, maximum=60.0,
                  doc="disarm if armed on the ground without taking off this long, s (-1: never)"),
        ParamSpec("QP_SIM_LOSS_T", 0.5, minimum=0.1, maximum=60.0,
                  doc="real-time simulator: no HIL_SENSOR this long (wall s) and its sensors are lost"),
        ParamSpec("QP_LINK_LAT_MS", 0.0, minimum=0.0, maximum=1000.0,
                  doc="lockstep link latency: a setpoint takes effect this many simulated ms after its sample"),
        ParamSpec("MAV_SYS_ID", float(system_id), INT32, 1, 254, "MAVLink system id", read_only=True),
        ParamSpec("MAV_COMP_ID", 1.0, INT32, 1, 1, "MAVLink component id", read_only=True),
        ParamSpec("MAV_TYPE", float(mavlink.MAV_TYPE_QUADROTOR), INT32, 2, 2, "vehicle type (quadrotor)",
                  read_only=True),
    ]


def failsafe_params() -> list[ParamSpec]:
    """Data-link loss, battery and geofence (autopilot.failsafes): PX4's names, defaults and values."""
    return [
        ParamSpec("COM_DL_LOSS_T", 10.0, minimum=1.0, maximum=300.0,
                  doc="GCS heartbeat loss timeout, simulated s (PX4 allows 5 s and more)"),
        ParamSpec("NAV_DLL_ACT", 0.0, INT32, 0, 3, "GCS loss action: 0 disabled, 1 hold, 2 return, 3 land"),
        ParamSpec("BAT_LOW_THR", 0.15, minimum=0.12, maximum=0.5, doc="low battery level, fraction of the charge"),
        ParamSpec("BAT_CRIT_THR", 0.07, minimum=0.05, maximum=0.5,
                  doc="critical battery level (arming refused below), fraction of the charge"),
        ParamSpec("BAT_EMERGEN_THR", 0.05, minimum=0.03, maximum=0.5,
                  doc="emergency battery level, fraction of the charge"),
        ParamSpec("SIM_BAT_MIN_PCT", 50.0, minimum=0.0, maximum=100.0,
                  doc="the simulated pack stops draining here, % (unless it started below: --battery-charge)"),
        ParamSpec("COM_LOW_BAT_ACT", 0.0, INT32, 0, 3,
                  "low battery action: 0 warn, 2 land, 3 return at critical and land at emergency",
                  allowed=(0.0, 2.0, 3.0)),
        ParamSpec("GF_MAX_HOR_DIST", 0.0, minimum=0.0, maximum=10000.0,
                  doc="geofence: horizontal distance from home, m (0: off)"),
        ParamSpec("GF_MAX_VER_DIST", 0.0, minimum=0.0, maximum=10000.0,
                  doc="geofence: height above home, m (0: off)"),
        ParamSpec("GF_ACTION", 2.0, INT32, 0, 5, "geofence breach action: 0 none, 1 warn, 2 hold, 3 return, 5 land",
                  allowed=(0.0, 1.0, 2.0, 3.0, 5.0)),
    ]


#: PX4-Autopilot src/modules/ekf2/ekf2_params.c (v1.13; the same defaults in v1.14's params yaml):
#: EKF2_PREDICT_US 10000, EKF2_TAU_VEL 0.25, EKF2_TAU_POS 0.25, EKF2_GYR_NOISE 0.015, EKF2_ACC_NOISE 0.35,
#: EKF2_GYR_B_NOISE 0.001, EKF2_ACC_B_NOISE 0.003,
#: EKF2_GBIAS_INIT 0.1, EKF2_ABIAS_INIT 0.2, EKF2_GYR_B_LIM 0.15, EKF2_ABL_LIM 0.4, EKF2_GPS_P_NOISE 0.5,
#: EKF2_GPS_V_NOISE 0.3, EKF2_BARO_NOISE 3.5, EKF2_MAG_NOISE 0.05, EKF2_MAG_DECL 0, EKF2_GPS_P_GATE 5,
#: EKF2_GPS_V_GATE 5, EKF2_BARO_GATE 5, EKF2_MAG_GATE 3, EKF2_NOAID_TOUT 5 s, EKF2_GPS_DELAY 110 ms.
#: A fix is stamped on arrival (autopilot.estimator) and EKF2_GPS_DELAY goes back to when it was
#: measured, as PX4's ekf2; the launcher (tools.flight.estimator_params) sets it and EKF2_MAG_DECL
#: from the sensor profile the simulator flies (px4-sitl: 120 ms, Gazebo's GPS plugin; 3.3°, the WMM
#: at PX4's home), as a PX4 user sets them for the receiver fitted and PX4's WMM looks the declination
#: up.  EKF2_GPS_P_NOISE and EKF2_GPS_V_NOISE differ: PX4's 0.5 m and 0.3 m/s floors guard a real
#: receiver whose eph is optimistic; the simulator's receiver reports its true 1σ (px4-sitl: 2.6 cm,
#: 1.9 cm/s, Gauss-Markov), and under PX4's floors the filter takes the GPS in so slowly that the
#: accelerometer bias (σ 0.196 m/s², observable only as the vehicle turns) shows as 0.2-0.3 m errors
#: that rotate with the heading (measured: NLGL helix lap 0.35 m from the path, estimate 0.30 m RMS);
#: 5 cm and 5 cm/s take the fixes in at what they are worth.  COM_POS_FS_DELAY 1 s: PX4
#: commander_params.c.
def estimator_params() -> list[ParamSpec]:
    """The estimator choice and the EKF's noise, gates, delay and convergence (autopilot.estimator)."""
    return [
        ParamSpec("QP_EST", 0.0, INT32, 0, 1, "estimator, read at boot: 0 ground truth (ODOMETRY), 1 the onboard EKF"),
        ParamSpec("QP_EST_ACC", 0.0, INT32, 0, 1,
                  "ground truth's acceleration (the velocity loops' D signal), read at boot: 0 the accelerometer "
                  "(HIL_SENSOR, exact on ideal sensors), 1 the simulator's ground truth (HIL_STATE_QUATERNION, "
                  "then asked for every HIL step)"),
        ParamSpec("EKF2_PREDICT_US", 10000.0, INT32, 1000, 20000,
                  "µs between covariance predictions (the state is propagated at every IMU sample)"),
        ParamSpec("EKF2_GYR_NOISE", 0.015, minimum=0.0001, maximum=0.1, doc="rate gyro noise, rad/s"),
        ParamSpec("EKF2_ACC_NOISE", 0.35, minimum=0.01, maximum=1.0, doc="accelerometer noise, m/s²"),
        ParamSpec("EKF2_GYR_B_NOISE", 0.001, minimum=0.0, maximum=0.01, doc="gyro bias process noise, rad/s²"),
        ParamSpec("EKF2_ACC_B_NOISE", 0.003, minimum=0.0, maximum=0.01, doc="accel bias process noise, m/s³"),
        ParamSpec("EKF2_GBIAS_INIT", 0.1, minimum=0.0, maximum=0.2, doc="1σ gyro switch-on bias, rad/s"),
        ParamSpec("EKF2_ABIAS_INIT", 0.2, minimum=0.0, maximum=0.5, doc="1σ accel switch-on bias, m/s²"),
        ParamSpec("EKF2_GYR_B_LIM", 0.15, minimum=0.0, maximum=0.4, doc="gyro bias learning limit, rad/s"),
        ParamSpec("EKF2_ABL_LIM", 0.4, minimum=0.0, maximum=0.8, doc="accel bias learning limit, m/s²"),
        ParamSpec("EKF2_GPS_P_NOISE", 0.05, minimum=0.01, maximum=10.0,
                  doc="GPS position noise, m: the floor under the receiver's eph/epv (PX4 0.5 m, see above)"),
        ParamSpec("EKF2_GPS_V_NOISE", 0.05, minimum=0.01, maximum=5.0,
                  doc="GPS velocity noise, m/s (PX4 0.3 m/s, see above)"),
        ParamSpec("EKF2_BARO_NOISE", 3.5, minimum=0.01, maximum=15.0, doc="barometric height noise, m"),
        ParamSpec("EKF2_MAG_NOISE", 0.05, minimum=0.001, maximum=1.0, doc="magnetometer noise, gauss per axis"),
        ParamSpec("EKF2_MAG_DECL", 0.0, minimum=-180.0, maximum=180.0, doc="magnetic declination, deg"),
        ParamSpec("EKF2_TAU_VEL", 0.25, minimum=0.0, maximum=1.0,
                  doc="time constant of the output's attitude and velocity tracking of the filter, s"),
        ParamSpec("EKF2_TAU_POS", 0.25, minimum=0.0, maximum=1.0,
                  doc="time constant of the output's position tracking of the filter, s"),
        ParamSpec("EKF2_GPS_DELAY", 110.0, minimum=0.0, maximum=300.0, doc="GPS measurement delay, ms"),
        ParamSpec("EKF2_GPS_P_GATE", 5.0, minimum=1.0, maximum=100.0, doc="GPS position gate, σ"),
        ParamSpec("EKF2_GPS_V_GATE", 5.0, minimum=1.0, maximum=100.0, doc="GPS velocity gate, σ"),
        ParamSpec("EKF2_BARO_GATE", 5.0, minimum=1.0, maximum=100.0, doc="baro height gate, σ"),
        ParamSpec("EKF2_MAG_GATE", 3.0, minimum=1.0, maximum=100.0, doc="magnetometer gate, σ"),
        ParamSpec("EKF2_NOAID_TOUT", 5e6, INT32, 5e5, 1e7,
                  "µs without horizontal aiding before the position estimate is invalid"),
        ParamSpec("COM_POS_FS_DELAY", 1.0, minimum=1.0, maximum=100.0,
                  doc="position estimate invalid this long (s) before the navigation failsafe lands"),
        # convergence (the pre-arm check): quadpath's own, no PX4 counterpart with these semantics
        ParamSpec("QP_EKF_REQ_EPH", 1.0, minimum=0.01, maximum=100.0,
                  doc="EKF converged: horizontal position 1σ below this, m"),
        ParamSpec("QP_EKF_REQ_EVH", 0.5, minimum=0.01, maximum=10.0, doc="EKF converged: velocity 1σ below this, m/s"),
        ParamSpec("QP_EKF_REQ_ATT", 5.0, minimum=0.1, maximum=90.0, doc="EKF converged: attitude 1σ below this, deg"),
        ParamSpec("QP_EKF_REQ_T", 1.0, minimum=0.0, maximum=60.0,
                  doc="EKF converged: the accuracies held this long with GPS, simulated s"),
    ]


def load_gains(path: Path | str = GAINS_FILE) -> list[ParamSpec]:
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    specs = []
    for (section, key), name in GAIN_PARAMS.items():
        try:
            value = float(data[section][key])
        except KeyError:
            raise ValueError(f"{path}: missing [{section}] {key}") from None
        specs.append(ParamSpec(name, value, minimum=0.0, maximum=1e4, doc=f"Table 3 [{section}] {key}"))
    return specs


class ParamStore:
    """Typed values with bounds; listeners hear every accepted change at once (in flight too)."""

    def __init__(self, specs: list[ParamSpec]):
        self.specs = {s.name: s for s in specs}
        self.order = [s.name for s in specs]
        self._index = {name: i for i, name in enumerate(self.order)}
        self.values = {s.name: s.default for s in specs}
        self._listeners: list[Callable[[str, float], None]] = []

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def index(self, name: str) -> int:
        return self._index[name]

    def on_change(self, listener: Callable[[str, float], None]) -> None:
        self._listeners.append(listener)

    def set(self, name: str, value: float) -> tuple[bool, str]:
        spec = self.specs.get(name)
        if spec is None:
            return False, f"unknown parameter {name}"
        if spec.read_only:
            return False, f"{name} is read-only"
        if not math.isfinite(value):
            return False, f"{name}: not a finite number"
        if spec.kind == INT32:
            value = float(round(value))
        if not spec.minimum <= value <= spec.maximum:
            return False, f"{name}: {value:g} outside [{spec.minimum:g}, {spec.maximum:g}]"
        if spec.allowed and value not in spec.allowed:
            return False, f"{name}: {value:g} not one of {', '.join(f'{v:g}' for v in spec.allowed)}"
        self.values[name] = value
        for listener in self._listeners:
            listener(name, value)
        return True, ""


# --- the MAVLink parameter protocol -------------------------------------------------------------
def encode_value(spec: ParamSpec, value: float) -> float:
    """Byte-wise encoding: an INT32 travels as the float with the same four bytes."""
    if spec.kind == INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


#: byte-wise integer types: the integer's bytes sit at the start of the float's four (little-endian)
BYTEWISE_FORMATS = {
    INT32: "<i", mavlink.MAV_PARAM_TYPE_UINT32: "<I", mavlink.MAV_PARAM_TYPE_INT16: "<h",
    mavlink.MAV_PARAM_TYPE_UINT16: "<H", mavlink.MAV_PARAM_TYPE_INT8: "<b", mavlink.MAV_PARAM_TYPE_UINT8: "<B",
}


def decode_value(kind: int, wire_value: float) -> float:
    """The value a PARAM_SET means, read by the type the sender gave; NaN (refused) for the 64-bit
    types, which cannot travel in a float."""
    fmt = BYTEWISE_FORMATS.get(kind)
    if fmt is not None:
        raw = struct.pack("<f", wire_value)
        return float(struct.unpack(fmt, raw[:struct.calcsize(fmt)])[0])
    if kind == REAL32:
        return float(wire_value)
    return math.nan


def param_id(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0].strip()


class ParamReplies(NamedTuple):
    """What one parameter message is answered with: to the requesting link only (a read or the
    list, as PX4 does), and to every link (the value after a set, so every ground station sees it)."""

    to_sender: list
    to_all: list


class ParamProtocol:
    """Answers PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET for one parameter store.

    Every read and list item is answered with PARAM_VALUE, every set with PARAM_VALUE carrying the
    value now in force, changed or not (compat facts §6).  What cannot be answered that way gets
    PARAM_ERROR too: an unknown name or index, a refused write (read-only, out of range, not finite)."""

    def __init__(self, store: ParamStore, system_id: int, component_id: int, notify: Callable[[str], None]):
        self.store = store
        self.system_id = system_id
        self.component_id = component_id
        self.notify = notify
        self._listed_at: dict[tuple[int, int], float] = {}  # requester -> wall time of its last list
        self.refused = 0

    def value_message(self, name: str):
        spec = self.store.specs[name]
        return mavlink.MAVLink_param_value_message(
            name.encode(), encode_value(spec, self.store[name]), spec.kind, len(self.store.order),
            self.store.index(name))

    def handle(self, msg) -> ParamReplies | None:
        """The replies to one message, or None if it is not for us / not a request."""
        kind = msg.get_type()
        if kind not in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            return None
        if msg.target_system not in (0, self.system_id) or msg.target_component not in (0, self.component_id):
            return None
        requester = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "PARAM_REQUEST_LIST":
            now = time.monotonic()
            if now - self._listed_at.get(requester, -math.inf) < LIST_MIN_INTERVAL_S:
                self.refused += 1
                return ParamReplies([], [])
            self._listed_at[requester] = now
            return ParamReplies([self.value_message(n) for n in self.store.order], [])
        if kind == "PARAM_REQUEST_READ":
            if msg.param_index >= 0:
                if msg.param_index >= len(self.store.order):
                    return ParamReplies([self._error(requester, "", msg.param_index, DOES_NOT_EXIST)], [])
                return ParamReplies([self.value_message(self.store.order[msg.param_index])], [])
            name = param_id(msg.param_id)
            if name not in self.store.specs:
                return ParamReplies([self._error(requester, name, -1, DOES_NOT_EXIST)], [])
            return ParamReplies([self.value_message(name)], [])
        name = param_id(msg.param_id)
        if name not in self.store.specs:
            self.refused += 1
            self.notify(f"Param set refused: unknown {name}")
            return ParamReplies([self._error(requester, name, -1, DOES_NOT_EXIST)], [])
        spec = self.store.specs[name]
        ok, reason = self.store.set(name, decode_value(msg.param_type, msg.param_value))
        if ok:
            return ParamReplies([], [self.value_message(name)])
        self.refused += 1
        self.notify(f"Param set refused: {reason}")
        error = READ_ONLY if spec.read_only else VALUE_OUT_OF_RANGE
        return ParamReplies([self._error(requester, name, self.store.index(name), error)],
                            [self.value_message(name)])  # the value in force, then why

    def _error(self, requester: tuple[int, int], name: str, index: int, error: int):
        return mavlink.MAVLink_param_error_message(*requester, name.encode(), index, error)
