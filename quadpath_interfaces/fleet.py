"""Several vehicles in one world (DESIGN §11): their names, ports, system ids, origins and files.

PX4's multi-instance conventions (reference/signing-failsafes-scale-facts.md §3), vehicle i = 0…N−1:
simulator link 4560+i, ``MAV_SYS_ID`` i+1, API link bound at 14580+i sending to 14540+i (14549 past
i = 9, as PX4, whose 14540+10 would be the GCS port), GCS link bound at 18570+i sending to 14550 — one
port for every vehicle, so one ground station sees them all.  A stack on free ports keeps the same
structure: one base port per link, plus i.

Each vehicle's local frame (its LOCAL_POSITION_NED, its path, its truth log) has its own origin, as a
PX4 vehicle's local frame starts where it was spawned: vehicle i's origin sits ``origin_ned(i)`` from
the world's, a row ``spacing_m`` apart (PX4's Gazebo script spawns instance n 3 m from the last), and
its home (the geodetic point of that origin, what its GPS and GLOBAL_POSITION_INT are relative to) is
the world's home moved there.  So a vehicle flies exactly what it would fly alone, and the world's
positions — where the vehicles are relative to one another — are origin + local position.

One vehicle alone keeps everything as it always was: name ``quad``, the ports above with i = 0, origin
at home, files without a suffix (``truth.bin``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from quadpath_interfaces.bus import DEFAULT_VEHICLE
from quadpath_interfaces.geodesy import Home

SIM_PORT = 4560
GCS_BIND_PORT = 18570
GCS_REMOTE_PORT = 14550
API_BIND_PORT = 14580
API_REMOTE_PORT = 14540
#: PX4's px4-rc.mavlink: "for i > 9, remote = 14549" (14540+10 would be the GCS port 14550)
API_REMOTE_PAST_NINE = 14549
#: m between neighbours' origins: PX4's gazebo-classic sitl_multiple_run.sh spawns instance N at Y = 3·N m
DEFAULT_SPACING_M = 3.0
#: clearance kept between two spawned vehicles' contact spheres (m), whatever spacing is asked for
SPAWN_CLEARANCE_M = 0.5
MAX_VEHICLES = 254  # MAV_SYS_ID is 1..254 (255 is the ground station's)


def vehicle_names(count: int, given: list[str] | None = None) -> list[str]:
    """The vehicles' names on zenoh: ``quad`` for one (today's name), ``quad0 … quad{N−1}`` for
    more, or ``given`` (as many as vehicles, distinct, each a plain zenoh key chunk)."""
    if not 1 <= count <= MAX_VEHICLES:
        raise ValueError(f"the number of vehicles must be within 1..{MAX_VEHICLES}, not {count}")
    if given:
        names = [n.strip() for n in given]
        if len(names) != count:
            raise ValueError(f"{len(names)} vehicle names for {count} vehicles")
        if len(set(names)) != count:
            raise ValueError(f"vehicle names must differ: {', '.join(names)}")
        bad = [n for n in names if not n or any(c in n for c in "/*$?# ")]
        if bad:
            raise ValueError(f"a vehicle name is one zenoh key chunk (no / * $ ? # or space): {bad[0]!r}")
        return names
    return [DEFAULT_VEHICLE] if count == 1 else [f"{DEFAULT_VEHICLE}{i}" for i in range(count)]


def system_id(index: int) -> int:
    """MAV_SYS_ID of vehicle ``index`` (PX4's rcS: px4_instance + 1)."""
    return index + 1


@dataclass(frozen=True)
class VehiclePorts:
    """The UDP ports of one vehicle on 127.0.0.1."""

    sim: int
    gcs_bind: int
    gcs_remote: int
    api_bind: int
    api_remote: int


def vehicle_ports(index: int, sim: int = SIM_PORT, gcs_bind: int = GCS_BIND_PORT, gcs_remote: int = GCS_REMOTE_PORT,
                  api_bind: int = API_BIND_PORT, api_remote: int = API_REMOTE_PORT) -> VehiclePorts:
    """Vehicle ``index``'s ports from the bases of vehicle 0: each base + index, the GCS remote shared."""
    remote = API_REMOTE_PAST_NINE if api_remote == API_REMOTE_PORT and index > 9 else api_remote + index
    return VehiclePorts(sim + index, gcs_bind + index, gcs_remote, api_bind + index, remote)


def row_bearing(heading_rad: float) -> float:
    """The bearing (rad from north) along which the vehicles' origins line up for vehicles that start
    facing ``heading_rad``: to their right, so each flies its course abreast of the last."""
    return heading_rad + 0.5 * math.pi


def origins_ned(count: int, spacing_m: float = DEFAULT_SPACING_M, bearing_rad: float = 0.0) -> list[tuple]:
    """Each vehicle's origin in the world's NED frame: vehicle 0 at the world's origin, vehicle i
    ``i·spacing_m`` along ``bearing_rad`` (from north, horizontal)."""
    if count > 1 and not (math.isfinite(spacing_m) and spacing_m > 0.0):
        raise ValueError(f"the spacing of the vehicles must be a positive number of metres, not {spacing_m}")
    c, s = math.cos(bearing_rad), math.sin(bearing_rad)
    return [(0.0, 0.0, 0.0)] + [(i * spacing_m * c, i * spacing_m * s, 0.0) for i in range(1, count)]


def check_spacing(spacing_m: float, contact_distance_m: float) -> None:
    """Spawned vehicles never overlap: the row's spacing must exceed the contact distance (two arm
    lengths) by SPAWN_CLEARANCE_M."""
    if not spacing_m >= contact_distance_m + SPAWN_CLEARANCE_M:
        raise ValueError(f"vehicles {spacing_m:g} m apart would spawn within {SPAWN_CLEARANCE_M} m of touching "
                         f"(contact at {contact_distance_m:g} m): give a spacing of at least "
                         f"{contact_distance_m + SPAWN_CLEARANCE_M:g} m")


def vehicle_home(home: Home, origin_ned: tuple) -> Home:
    """The geodetic point of a vehicle's local origin: the world's home moved to ``origin_ned``."""
    if not any(origin_ned):
        return home
    return Home(*home.to_global(*origin_ned))


def vehicle_file(path: Path, name: str, count: int) -> Path:
    """A per-vehicle file of a run: ``path`` itself for one vehicle, ``<stem>_<name><suffix>`` for
    more (truth.bin -> truth_quad1.bin)."""
    path = Path(path)
    return path if count == 1 else path.with_name(f"{path.stem}_{name}{path.suffix}")
