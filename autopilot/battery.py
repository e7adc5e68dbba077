"""A simple battery: a 4S LiPo whose current follows the motor commands (enough for BATTERY_STATUS
and SYS_STATUS to tell a pilot something true about the flight's energy).

As PX4 SITL's simulated battery, it stops draining at a floor (``SIM_BAT_MIN_PCT``, 50 %), so a long
simulated session never trips the battery failsafes; a pack that starts below the floor
(``--battery-charge``, a test of those failsafes) drains to empty."""

from __future__ import annotations

from typing import NamedTuple


class BatteryReading(NamedTuple):
    """What BATTERY_STATUS and SYS_STATUS report."""

    cells: int
    voltage: float  # V
    current: float  # A
    consumed_mah: float
    remaining_percent: float
    charge_state: int  # MAV_BATTERY_CHARGE_STATE: the failsafe's warning level (autopilot.failsafes)


class Battery:
    def __init__(self, cells: int = 4, capacity_mah: float = 5000.0, full_cell_v: float = 4.2,
                 empty_cell_v: float = 3.5, resistance_ohm: float = 0.02, max_current_a: float = 60.0,
                 idle_current_a: float = 0.4, initial_charge: float = 1.0, min_charge: float = 0.0):
        self.cells = cells
        self.capacity_mah = capacity_mah
        self.full_cell_v, self.empty_cell_v = full_cell_v, empty_cell_v
        self.resistance = resistance_ohm
        self.max_current = max_current_a
        self.idle_current = idle_current_a
        self.consumed_mah = (1.0 - initial_charge) * capacity_mah  # a pack not full at start (tests, what-ifs)
        self.initial_charge = initial_charge
        self.min_charge = min_charge  # the floor, 0..1 (SIM_BAT_MIN_PCT / 100)
        self.current = idle_current_a

    def update(self, motor_percent, dt: float) -> None:
        # Propeller power grows with rpm³, current roughly with throttle^1.5 for a fixed voltage.
        load = sum((max(m, 0.0) / 100.0) ** 1.5 for m in motor_percent) / 4.0
        self.current = self.idle_current + self.max_current * load
        limit = (1.0 - self.floor) * self.capacity_mah
        if self.consumed_mah < limit:  # a floor raised later does not recharge the pack
            self.consumed_mah = min(self.consumed_mah + self.current * dt / 3.6, limit)

    @property
    def floor(self) -> float:
        """The charge the pack stops draining at: the floor, or empty for a pack started below it."""
        return self.min_charge if self.initial_charge > self.min_charge else 0.0

    @property
    def remaining(self) -> float:
        """The charge left, 0..1 (PX4's battery_status.remaining)."""
        return max(0.0, 1.0 - self.consumed_mah / self.capacity_mah)

    @property
    def remaining_percent(self) -> float:
        return 100.0 * self.remaining

    @property
    def voltage(self) -> float:
        cell = self.empty_cell_v + (self.full_cell_v - self.empty_cell_v) * self.remaining_percent / 100.0
        return self.cells * cell - self.resistance * self.current

    def reading(self, charge_state: int) -> BatteryReading:
        return BatteryReading(self.cells, self.voltage, self.current, self.consumed_mah, self.remaining_percent,
                              charge_state)
