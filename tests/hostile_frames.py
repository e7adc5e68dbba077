"""Datagrams no well-behaved MAVLink sender writes, for the robustness tests (test_mavlink_hygiene,
test_robustness).  Everything comes from a seeded ``random.Random``, so a failing run replays exactly.

Three families, each containing the one before:

* **junk** (``HostileFrames.junk``): no valid frame at all — random bytes, truncated frames, wrong
  CRCs, flipped bits, unknown message ids.
* **inert** (``HostileFrames.inert``): nothing the autopilot may act on or answer — junk, MAVLink 1
  frames, well-formed commands, setpoints and parameter writes for another system or component.  A
  lockstep flight flooded with it must fly bit-identically.
* **hostile** (``HostileFrames.hostile``): the inert kinds plus frames *for us* whose content is
  non-finite: NaN/Inf in setpoints (built on the hover setpoint, so one that is legitimately taken —
  NaN means "not commanded" — still holds the hover), commands with an infinite parameter or
  COMMAND_INT's "unset" marker in a COMMAND_LONG, PARAM_SET of NaN/Inf or of a name that is not text.
  Each must be refused; the refusals are answered and told, so they are not for lockstep floods.
"""

from __future__ import annotations

import math
import random
import struct

from pymavlink import mavutil

from quadpath_interfaces.mavlink import mavlink as M

NAN, INF = math.nan, math.inf
US = (1, 1)  # the autopilot's system and component
REAL32 = M.MAV_PARAM_TYPE_REAL32
#: the hover setpoint's type mask: position (+ yaw in the first), nothing else (PX4's bits)
POSITION_YAW_MASK, POSITION_MASK = 2552, 3576
#: commands the autopilot implements: a well-formed one of these for us would act, so the hostile ones
#: carry an infinite parameter and the inert ones are addressed to someone else
HANDLED_COMMANDS = (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
                    M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_DO_REPOSITION,
                    M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_MISSION_START,
                    M.MAV_CMD_USER_1)
PARAM_NAMES = (b"QP_ALT_KP", b"MPC_XY_VEL_MAX", b"COM_OF_LOSS_T", b"MIS_TAKEOFF_ALT", b"QP_LINK_LAT_MS")
SETPOINT_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate")


def encoder(system: int = 250, component: int = 190) -> M.MAVLink:
    """A pymavlink encoder that writes nowhere: frames come from ``msg.pack(encoder)``."""
    return M.MAVLink(None, srcSystem=system, srcComponent=component)


def garbage(mav: M.MAVLink, rng: random.Random) -> list[bytes]:
    """A short fixed list of datagrams no valid sender would write, built from a real frame: half a
    frame, a bad CRC, an unknown id, a header claiming more than there is, a signed frame of junk,
    empty and one-byte datagrams, random bytes, and a frame cut by the datagram's end."""
    frame = bytes(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
                  .pack(mav))
    bad_crc = frame[:-1] + bytes([frame[-1] ^ 0xFF])
    unknown_id = bytes([0xFD, 4, 0, 0, 7, 255, 190, 0x00, 0xFF, 0xFF]) + b"\x01\x02\x03\x04" + b"\x00\x00"
    claims_more = bytes([0xFD, 255, 0, 0, 8, 255, 190, 76, 0, 0]) + b"\x00" * 20
    signed_garbage = bytes([0xFD, 1, 0x01, 0, 9, 255, 190, 0, 0, 0, 0]) + bytes(15)
    out = [frame[: len(frame) // 2], bad_crc, unknown_id, claims_more, signed_garbage, b"", b"\xfd", b"\xfe\x09"]
    out += [random_bytes(rng, 1, 300) for _ in range(50)]
    out.append(bytes([0xFD]) * 500 + frame[:5])  # a frame cut by the next datagram
    return out


def random_bytes(rng: random.Random, low: int, high: int) -> bytes:
    return rng.randbytes(rng.randint(low, high))


class HostileFrames:
    """Seeded frames of every hostile kind; ``hover`` = (north, east, down, yaw rad) of the hold, which
    the setpoints for us are built on."""

    def __init__(self, rng: random.Random, hover: tuple[float, float, float, float] = (0.0, 0.0, -2.5, 0.0),
                 mav: M.MAVLink | None = None):
        self.rng = rng
        self.hover = hover
        self.mav = mav or encoder()
        self.counts: dict[str, int] = {}
        self._junk = (self.random_bytes, self.truncated, self.wrong_crc, self.flipped_bit, self.unknown_id)
        self._inert = self._junk + (self.mavlink1, self.misaddressed, self.misaddressed)
        self._for_us = (self.nonfinite_setpoint, self.nonfinite_actuators, self.nonfinite_command,
                        self.unset_marker_command, self.nonfinite_param_set, self.unreadable_param_set)

    @property
    def kinds(self) -> set[str]:
        """The names of every kind ``hostile`` draws from (``counts`` is keyed by them)."""
        return {kind.__name__ for kind in self._inert + self._for_us}

    # --- the two families -------------------------------------------------------------------------
    def junk(self) -> bytes:
        """Not a valid frame at all: nothing in it decodes."""
        return self._pick(self._junk)

    def inert(self) -> bytes:
        return self._pick(self._inert)

    def hostile(self) -> bytes:
        return self._pick(self._inert + self._for_us)

    def datagrams(self, frames: int, family: str = "hostile") -> list[bytes]:
        """``frames`` frames (or pieces of junk) of a family ("junk", "inert" or "hostile") in
        datagrams of one to four: several in one datagram also tests that a bad one does not take its
        neighbours with it."""
        make = {"junk": self.junk, "inert": self.inert, "hostile": self.hostile}[family]
        out, left = [], frames
        while left > 0:
            n = 1 if self.rng.random() < 0.8 else min(left, self.rng.randint(2, 4))
            out.append(b"".join(make() for _ in range(n)))
            left -= n
        return out

    def _pick(self, kinds) -> bytes:
        kind = self.rng.choice(kinds)
        self.counts[kind.__name__] = self.counts.get(kind.__name__, 0) + 1
        return kind()

    # --- inert ------------------------------------------------------------------------------------
    def random_bytes(self) -> bytes:
        return random_bytes(self.rng, 1, 280)

    def truncated(self) -> bytes:
        frame = self.valid_elsewhere()
        return frame[: self.rng.randint(1, len(frame) - 1)]

    def wrong_crc(self) -> bytes:
        frame = bytearray(self.valid_elsewhere() if self.rng.random() < 0.5 else self._for_us_frame())
        frame[-self.rng.randint(1, 2)] ^= self.rng.randint(1, 255)
        return bytes(frame)

    def flipped_bit(self) -> bytes:
        """One bit flipped past the magic byte, in a frame that would act if it arrived whole: the CRC
        catches every single-bit error."""
        frame = bytearray(self._for_us_frame() if self.rng.random() < 0.5 else self.valid_elsewhere())
        frame[self.rng.randint(1, len(frame) - 1)] ^= 1 << self.rng.randint(0, 7)
        return bytes(frame)

    def unknown_id(self) -> bytes:
        """A well-formed MAVLink 2 frame (its CRC without a CRC_EXTRA: nobody knows the id) of an id
        the dialect does not define."""
        rng = self.rng
        while (msg_id := rng.randint(1, 2**24 - 1)) in M.mavlink_map:
            pass
        payload = random_bytes(rng, 0, 60)
        header = struct.pack("<BBBBBBB", len(payload), 0, 0, rng.randint(0, 255), 250, 190, 0)[:-1]
        header += struct.pack("<I", msg_id)[:3]
        crc = mavutil.x25crc(header + payload).crc
        return b"\xfd" + header + payload + struct.pack("<H", crc)

    def mavlink1(self) -> bytes:
        """A MAVLink 1 frame (valid CRC) of something for someone else, or a non-finite one for us
        with its CRC broken: quadpath speaks MAVLink 2, and neither kind may act."""
        if self.rng.random() < 0.5:
            return bytes(self._elsewhere_message().pack(self.mav, force_mavlink1=True))
        frame = bytearray(self._nonfinite_message().pack(self.mav, force_mavlink1=True))
        frame[-1] ^= 0x5A
        return bytes(frame)

    def misaddressed(self) -> bytes:
        return self.valid_elsewhere()

    def valid_elsewhere(self) -> bytes:
        return bytes(self._elsewhere_message().pack(self.mav))

    def _elsewhere(self) -> tuple[int, int]:
        """Another vehicle, or another component of ours (never 0: broadcasts are for us)."""
        rng = self.rng
        if rng.random() < 0.5:
            return rng.randint(2, 254), rng.randint(0, 255)
        return US[0], rng.randint(2, 255)

    def _elsewhere_message(self):
        """A well-formed message with finite, plausible content that would act were it for us."""
        rng = self.rng
        system, component = self._elsewhere()
        kind = rng.randrange(7)
        if kind == 0:
            cmd = rng.choice(HANDLED_COMMANDS)
            return M.MAVLink_command_long_message(system, component, cmd, 0, *self._finite_params(7))
        if kind == 1:
            cmd = rng.choice(HANDLED_COMMANDS)
            p = self._finite_params(4)
            return M.MAVLink_command_int_message(system, component, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 0,
                                                 *p, rng.randint(-2**31, 2**31 - 1), rng.randint(-2**31, 2**31 - 1),
                                                 rng.uniform(-50, 50))
        if kind == 2:
            values = [rng.uniform(-20, 20) for _ in SETPOINT_FIELDS]
            return M.MAVLink_set_position_target_local_ned_message(0, system, component, M.MAV_FRAME_LOCAL_NED,
                                                                   rng.choice((POSITION_YAW_MASK, 3527, 2503)),
                                                                   *values)
        if kind == 3:
            controls = [rng.uniform(-1, 1) for _ in range(8)]
            return M.MAVLink_set_actuator_control_target_message(0, 0, system, component, controls)
        if kind == 4:
            return M.MAVLink_param_set_message(system, component, rng.choice(PARAM_NAMES), rng.uniform(0, 5), REAL32)
        if kind == 5:  # SET_MODE names a system only
            return M.MAVLink_set_mode_message(rng.randint(2, 254), 1, rng.choice((0x06040000, 0x04040000, 0x00060000)))
        return M.MAVLink_mission_clear_all_message(system, component, 0)

    def _finite_params(self, n: int) -> list[float]:
        return [self.rng.choice((0.0, 1.0, 21196.0, self.rng.uniform(-1e3, 1e3))) for _ in range(n)]

    # --- for us, non-finite -------------------------------------------------------------------------
    def _for_us_frame(self) -> bytes:
        return bytes(self._nonfinite_message().pack(self.mav))

    def _nonfinite_message(self):
        return self.rng.choice((self._nonfinite_setpoint_message, self._nonfinite_command_message,
                                self._nonfinite_param_message))()

    def nonfinite_setpoint(self) -> bytes:
        return bytes(self._nonfinite_setpoint_message().pack(self.mav))

    def _nonfinite_setpoint_message(self):
        """The hover setpoint with one to three fields NaN or ±Inf: refused (Inf anywhere, x without y)
        or, where NaN only leaves an axis uncommanded, still the hover."""
        rng = self.rng
        north, east, down, yaw = self.hover
        values = dict(zip(SETPOINT_FIELDS, (north, east, down, 0, 0, 0, 0, 0, 0, yaw, 0)))
        for name in rng.sample(SETPOINT_FIELDS, rng.randint(1, 3)):
            values[name] = rng.choice((NAN, INF, -INF))
        return M.MAVLink_set_position_target_local_ned_message(0, *US, M.MAV_FRAME_LOCAL_NED,
                                                               rng.choice((POSITION_YAW_MASK, POSITION_MASK)),
                                                               *(values[k] for k in SETPOINT_FIELDS))

    def nonfinite_actuators(self) -> bytes:
        """Thrust and torques with an infinite one among the four read (NaN alone would mean 0 thrust,
        a valid command): refused."""
        rng = self.rng
        controls = [rng.choice((NAN, rng.uniform(-1, 1))) for _ in range(8)]
        controls[rng.randrange(4)] = rng.choice((INF, -INF))
        return bytes(M.MAVLink_set_actuator_control_target_message(0, 0, *US, controls).pack(self.mav))

    def nonfinite_command(self) -> bytes:
        return bytes(self._nonfinite_command_message().pack(self.mav))

    def _nonfinite_command_message(self):
        """A command the autopilot implements (or one it does not), for us, with an infinite
        parameter: DENIED (or UNSUPPORTED) before any handler looks at it."""
        rng = self.rng
        cmd = rng.choice(HANDLED_COMMANDS + (rng.randint(0, 65535),))
        p = self._finite_params(7)
        if rng.random() < 0.5:
            p[rng.randrange(7)] = rng.choice((INF, -INF))
            return M.MAVLink_command_long_message(*US, cmd, 0, *p)
        p[rng.choice((0, 1, 2, 3, 6))] = rng.choice((INF, -INF))  # COMMAND_INT's float fields
        return M.MAVLink_command_int_message(*US, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 0, *p[:4],
                                             rng.randint(-2**31, 2**31 - 1), rng.randint(-2**31, 2**31 - 1), p[6])

    def unset_marker_command(self) -> bytes:
        """COMMAND_LONG carrying COMMAND_INT's INT32_MAX "unset" in param5 and param6: DENIED (PX4)."""
        p = self._finite_params(7)
        p[4] = p[5] = float(2**31)
        return bytes(M.MAVLink_command_long_message(*US, self.rng.choice(HANDLED_COMMANDS), 0, *p).pack(self.mav))

    def nonfinite_param_set(self) -> bytes:
        return bytes(self._nonfinite_param_message().pack(self.mav))

    def _nonfinite_param_message(self):
        rng = self.rng
        return M.MAVLink_param_set_message(*US, rng.choice(PARAM_NAMES), rng.choice((NAN, INF, -INF)),
                                           rng.choice((REAL32, M.MAV_PARAM_TYPE_INT32, 77)))

    def unreadable_param_set(self) -> bytes:
        """A PARAM_SET whose name is not text at all, of a finite value."""
        name = bytes(self.rng.randint(0x80, 0xFF) for _ in range(16))
        return bytes(M.MAVLink_param_set_message(*US, name, 1.0, REAL32).pack(self.mav))
