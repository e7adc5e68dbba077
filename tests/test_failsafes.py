"""The failsafe monitors on hand-made timelines (autopilot.failsafes): thresholds, each event told once,
nothing undone when the cause goes away, off at 0; and the commander taking their actions (the
strongest one wins, a landing is never turned back into a hold) and refusing to arm as PX4 does."""

from __future__ import annotations

from autopilot.battery import Battery
from autopilot.commander import Commander
from autopilot.estimator import Estimate
from autopilot.failsafes import Action, BatteryLevel, BatteryMonitor, DataLinkMonitor, Failsafes, GeofenceMonitor
from autopilot.params import ParamStore, flight_params, load_gains
from quadpath_interfaces.mavlink import mavlink as M
from quadpath_interfaces.px4 import FlightMode
from quadpath_interfaces.records import VehicleState

DT = 0.004


def store(**params) -> ParamStore:
    s = ParamStore(load_gains() + flight_params(50.0, 1))
    for name, value in params.items():
        ok, why = s.set(name, value)
        assert ok, why
    return s


def estimate(t: float, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Estimate:
    state = VehicleState(t, x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return Estimate(state, 0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, -9.81))


# --- the parameters -------------------------------------------------------------------------------
def test_px4_names_defaults_and_values():
    s = store()
    assert {n: s[n] for n in ("COM_DL_LOSS_T", "NAV_DLL_ACT", "BAT_LOW_THR", "BAT_CRIT_THR", "BAT_EMERGEN_THR",
                              "COM_LOW_BAT_ACT", "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST", "GF_ACTION")} == {
        "COM_DL_LOSS_T": 10.0, "NAV_DLL_ACT": 0.0, "BAT_LOW_THR": 0.15, "BAT_CRIT_THR": 0.07,
        "BAT_EMERGEN_THR": 0.05, "COM_LOW_BAT_ACT": 0.0, "GF_MAX_HOR_DIST": 0.0, "GF_MAX_VER_DIST": 0.0,
        "GF_ACTION": 2.0}
    assert s.set("GF_ACTION", 4)[0] is False  # Terminate: not offered
    assert s.set("COM_LOW_BAT_ACT", 1)[0] is False  # PX4 dropped "Return" alone
    assert s.set("NAV_DLL_ACT", 5)[0] is False
    assert s.set("GF_ACTION", 5)[0] and s.set("COM_LOW_BAT_ACT", 3)[0]


# --- data link ------------------------------------------------------------------------------------
def test_data_link_loss_is_told_once_after_the_timeout_and_regain_once():
    link = DataLinkMonitor(store(NAV_DLL_ACT=3, COM_DL_LOSS_T=2))
    assert link.lost(0.0) and link.update(0.0) is None  # no GCS yet: lost for arming, nothing to tell
    link.gcs_heartbeat(1.0)
    assert not link.lost(1.0) and link.update(2.9) is None
    assert link.update(3.0) is None  # exactly the timeout: still there
    lost = link.update(3.004)
    assert lost.action == Action.LAND and lost.text == "Connection to ground station lost"
    assert lost.severity == M.MAV_SEVERITY_CRITICAL
    assert all(link.update(t) is None for t in (4.0, 10.0, 100.0))  # once
    link.gcs_heartbeat(100.0)
    regained = link.update(100.004)
    assert regained.action == Action.NONE and regained.text == "GCS connection regained"
    assert link.update(100.008) is None


def test_data_link_actions_and_off_at_zero():
    for value, action in ((1, Action.HOLD), (2, Action.RETURN), (3, Action.LAND)):
        link = DataLinkMonitor(store(NAV_DLL_ACT=value, COM_DL_LOSS_T=1))
        link.gcs_heartbeat(0.0)
        assert link.update(1.5).action == action
    silent = DataLinkMonitor(store(COM_DL_LOSS_T=1))  # NAV_DLL_ACT 0 (PX4's default)
    silent.gcs_heartbeat(0.0)
    assert [silent.update(t) for t in (1.5, 5.0)] == [None, None]
    silent.gcs_heartbeat(5.0)
    assert silent.update(5.004) is None  # nothing was told lost, so nothing is told regained


# --- battery --------------------------------------------------------------------------------------
def test_battery_levels_told_once_each_with_com_low_bat_act():
    def timeline(act: int) -> list:
        monitor = BatteryMonitor(store(COM_LOW_BAT_ACT=act))
        return [(e.action, e.text) for r in (0.5, 0.151, 0.149, 0.14, 0.0699, 0.06, 0.0499, 0.01, 0.0)
                if (e := monitor.update(r)) is not None]

    assert timeline(0) == [(Action.WARN, "Low battery level, return advised"),
                           (Action.WARN, "Critical battery level, land now"),
                           (Action.WARN, "Emergency battery level, land now")]
    assert [a for a, _ in timeline(2)] == [Action.WARN, Action.LAND, Action.LAND]
    assert timeline(3)[1:] == [(Action.RETURN, "Critical battery level, returning"),
                               (Action.LAND, "Emergency battery level, landing")]


def test_battery_level_only_rises_and_a_low_pack_starts_at_its_worst_level():
    monitor = BatteryMonitor(store(COM_LOW_BAT_ACT=3))
    assert monitor.update(0.06).action == Action.RETURN  # below low and critical: critical only
    assert monitor.level == BatteryLevel.CRITICAL and monitor.level.charge_state == M.MAV_BATTERY_CHARGE_STATE_CRITICAL
    assert monitor.update(0.5) is None and monitor.level == BatteryLevel.CRITICAL  # noise up: no recovery
    moved = BatteryMonitor(store(BAT_LOW_THR=0.3))
    assert moved.update(0.29).text == "Low battery level, return advised"


def test_the_pack_starts_at_its_initial_charge_and_drains_with_the_motors_to_its_floor():
    pack = Battery(initial_charge=0.16, min_charge=0.5)  # started below SIM_BAT_MIN_PCT: drains to empty
    assert abs(pack.remaining - 0.16) < 1e-12 and abs(pack.remaining_percent - 16.0) < 1e-9
    pack.update([40.0] * 4, 10.0)  # ten seconds near hover
    assert 0.14 < pack.remaining < 0.16
    pack.update([40.0] * 4, 1000.0)
    assert pack.remaining == 0.0
    full = Battery(min_charge=0.5)  # PX4 SITL's floor: an hour of flight never trips a battery failsafe
    for _ in range(3600):
        full.update([40.0] * 4, 1.0)
    assert full.remaining == 0.5
    full.min_charge = 0.6  # raised later: no recharge
    full.update([40.0] * 4, 1.0)
    assert full.remaining == 0.5
    full.min_charge = 0.0  # lowered (a PARAM_SET): drains on
    full.update([40.0] * 4, 10.0)
    assert full.remaining < 0.5


# --- geofence -------------------------------------------------------------------------------------
def test_geofence_breach_told_once_per_breach():
    fence = GeofenceMonitor(store(GF_MAX_HOR_DIST=5, GF_MAX_VER_DIST=10))
    assert fence.update(3.0, 4.0, 10.0) is None  # on both limits: inside
    breach = fence.update(3.0, 4.1, 2.0)
    assert breach.action == Action.HOLD and breach.text == "Geofence: 5.1 m from home (max 5 m)"
    assert fence.update(6.0, 0.0, 2.0) is None  # still out: once
    assert fence.update(4.8, 0.0, 2.0) is None  # in by less than GEOFENCE_REARM_M: the same breach
    assert fence.update(5.1, 0.0, 2.0) is None
    assert fence.update(1.0, 0.0, 2.0) is None  # well back inside: the next breach is told again
    assert fence.update(0.0, 0.0, 10.5).text == "Geofence: 10.5 m above home (max 10 m)"


def test_geofence_actions_and_off_at_zero():
    for value, action in ((1, Action.WARN), (2, Action.HOLD), (3, Action.RETURN), (5, Action.LAND)):
        assert GeofenceMonitor(store(GF_MAX_HOR_DIST=1, GF_ACTION=value)).update(2.0, 0.0, 0.0).action == action
    assert GeofenceMonitor(store(GF_MAX_HOR_DIST=1, GF_ACTION=0)).update(2.0, 0.0, 0.0) is None
    assert GeofenceMonitor(store()).update(1e4, 0.0, 1e4) is None  # both distances 0: off


# --- the commander acting on them -------------------------------------------------------------------
def flying(charge: float = 1.0, **params) -> tuple[Commander, Battery, list[str]]:
    """A commander with the monitors, armed and airborne at 5 m over home, in Hold."""
    s = store(**params)
    told: list[str] = []
    commander = Commander(s, lambda severity, text: told.append(text))
    pack = Battery(initial_charge=charge)
    commander.failsafes = Failsafes(s, pack)
    commander.failsafes.data_link.gcs_heartbeat(0.0)
    assert commander.arm(0.0, estimate(0.0)) == M.MAV_RESULT_ACCEPTED
    commander.update(DT, estimate(DT, z=5.0), DT)
    assert not commander.landed and commander.mode == FlightMode.LOITER
    return commander, pack, told


def test_data_link_loss_lands_and_regain_does_not_undo_it():
    commander, _, told = flying(NAV_DLL_ACT=3, COM_DL_LOSS_T=1)
    commander.update(1.5, estimate(1.5, z=5.0), DT)
    assert commander.mode == FlightMode.LAND and commander.failsafe == "data-link-loss"
    commander.failsafes.data_link.gcs_heartbeat(2.0)
    commander.update(2.004, estimate(2.004, z=4.0), DT)
    assert commander.mode == FlightMode.LAND and told[-1] == "GCS connection regained"
    assert told.count("Connection to ground station lost") == 1


def test_the_strongest_action_wins_and_a_landing_is_never_turned_into_a_hold():
    commander, pack, told = flying(charge=0.0705, COM_LOW_BAT_ACT=3, GF_MAX_HOR_DIST=3, RTL_RETURN_ALT=5)
    assert "Low battery level, return advised" in told  # a pack below 15 % is told so at once
    commander.update(0.1, estimate(0.1, x=4.0, z=5.0), DT)  # out of the fence: hold
    assert commander.mode == FlightMode.LOITER and commander.failsafe == "geofence"
    pack.consumed_mah = pack.capacity_mah * (1 - 0.069)
    commander.update(0.2, estimate(0.2, x=4.0, z=5.0), DT)  # critical: return beats hold
    assert commander.mode == FlightMode.RTL and commander.failsafe == "battery"
    pack.consumed_mah = pack.capacity_mah * (1 - 0.049)
    commander.update(0.3, estimate(0.3, x=3.0, z=5.0), DT)  # emergency: land beats return
    assert commander.mode == FlightMode.LAND
    commander.failsafes.geofence.breached = False  # a new breach while landing: told, not obeyed
    commander.update(0.4, estimate(0.4, x=4.0, z=4.0), DT)
    assert commander.mode == FlightMode.LAND and told.count("Geofence: 4.0 m from home (max 3 m)") == 2


def test_warn_only_failsafes_change_nothing():
    commander, pack, told = flying(GF_MAX_HOR_DIST=3, GF_ACTION=1)
    pack.consumed_mah = pack.capacity_mah * 0.99  # emergency, COM_LOW_BAT_ACT 0: warnings only
    commander.update(0.1, estimate(0.1, x=4.0, z=5.0), DT)
    assert commander.mode == FlightMode.LOITER and commander.failsafe is None
    assert told[-2:] == ["Emergency battery level, land now", "Geofence: 4.0 m from home (max 3 m)"]


def test_arming_refused_as_px4_without_a_gcs_below_the_critical_level_or_outside_the_fence():
    s = store(NAV_DLL_ACT=2)
    told: list[str] = []
    commander = Commander(s, lambda severity, text: told.append(text))
    pack = Battery(initial_charge=0.5)
    commander.failsafes = Failsafes(s, pack)
    assert commander.arm(0.0, estimate(0.0)) == M.MAV_RESULT_DENIED  # no GCS heartbeat yet
    assert told[-1] == "Preflight Fail: No connection to the GCS"
    commander.failsafes.data_link.gcs_heartbeat(0.0)
    pack.consumed_mah = pack.capacity_mah * 0.95
    assert commander.arm(0.0, estimate(0.0)) == M.MAV_RESULT_DENIED
    assert told[-1] == "Preflight Fail: battery level critical"
    assert commander.arm(0.0, estimate(0.0), force=True) == M.MAV_RESULT_ACCEPTED  # force skips the checks
    commander.disarm(0.0)
    pack.consumed_mah = 0.0
    assert s.set("GF_MAX_HOR_DIST", 3)[0]
    assert commander.arm(0.0, estimate(0.0, x=4.0)) == M.MAV_RESULT_DENIED
    assert told[-1] == "Preflight Fail: Vehicle outside geofence"
    assert s.set("GF_ACTION", 0)[0]
    assert commander.arm(0.0, estimate(0.0, x=4.0)) == M.MAV_RESULT_ACCEPTED  # no fence action: no check
    assert s.set("NAV_DLL_ACT", 0)[0]
    commander.disarm(0.0)
    pack.consumed_mah = 0.0
    assert commander.arm(100.0, estimate(100.0)) == M.MAV_RESULT_ACCEPTED  # link lost, but no action set
