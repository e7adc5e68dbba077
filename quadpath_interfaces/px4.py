"""PX4's custom modes as they travel in HEARTBEAT.custom_mode (compat facts §3).

custom_mode packs main_mode in bits 16–23 and sub_mode in bits 24–31.  MAV_CMD_DO_SET_MODE carries
them unpacked in param2 / param3."""

from __future__ import annotations

from enum import IntEnum


class MainMode(IntEnum):
    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE = 8


class AutoSubMode(IntEnum):
    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


class FlightMode(IntEnum):
    """The modes quadpath's autopilot flies, as packed custom_mode values."""

    POSCTL = MainMode.POSCTL << 16
    OFFBOARD = MainMode.OFFBOARD << 16
    TAKEOFF = (AutoSubMode.TAKEOFF << 24) | (MainMode.AUTO << 16)
    LOITER = (AutoSubMode.LOITER << 24) | (MainMode.AUTO << 16)
    MISSION = (AutoSubMode.MISSION << 24) | (MainMode.AUTO << 16)
    RTL = (AutoSubMode.RTL << 24) | (MainMode.AUTO << 16)
    LAND = (AutoSubMode.LAND << 24) | (MainMode.AUTO << 16)

    @property
    def main(self) -> int:
        return (self.value >> 16) & 0xFF

    @property
    def sub(self) -> int:
        return (self.value >> 24) & 0xFF

    @property
    def label(self) -> str:
        """PX4's name: POSCTL, OFFBOARD, AUTO.TAKEOFF …"""
        return self.name if self.main != MainMode.AUTO else f"AUTO.{self.name}"


def mode_from_parts(main: int, sub: int) -> FlightMode | None:
    """The mode for DO_SET_MODE's (param2, param3), or None if quadpath does not fly it."""
    value = (int(main) & 0xFF) << 16
    if int(main) == MainMode.AUTO:
        value |= (int(sub) & 0xFF) << 24
    try:
        return FlightMode(value)
    except ValueError:
        return None


def decode_custom_mode(custom_mode: int) -> FlightMode | None:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    return mode_from_parts(main, sub)
