"""The robot's two batteries (paper 2: the RMC reports the power status of each).

Main drives the wheels: it drains with distance and slowly with time. Aux runs the arm and
the computer: it drains with time and with each arm operation. On the charger both charge.
Levels are integrated lazily: `update(now)` brings them to world time `now`.
"""

from __future__ import annotations

from dataclasses import dataclass

from robot_agent.sim.settings import SimSettings


@dataclass(slots=True)
class Batteries:
    settings: SimSettings
    main: float = 100.0
    aux: float = 100.0
    charging: bool = False
    updated_at: float = 0.0

    def update(self, now: float) -> None:
        """Drain (or charge, on the charger) both batteries for the time since the last update."""
        minutes = max(0.0, now - self.updated_at) / 60.0
        self.updated_at = max(self.updated_at, now)
        s = self.settings
        if self.charging:
            self.main = min(100.0, self.main + s.charge_per_minute * minutes)
            self.aux = min(100.0, self.aux + s.charge_per_minute * minutes)
        else:
            self.main = max(0.0, self.main - s.main_per_minute * s.battery_scale * minutes)
            self.aux = max(0.0, self.aux - s.aux_per_minute * s.battery_scale * minutes)

    def drive(self, metres: float) -> None:
        """Drain the main battery for `metres` driven."""
        s = self.settings
        self.main = max(0.0, self.main - s.main_per_metre * s.battery_scale * abs(metres))

    def arm_operation(self) -> None:
        """Drain the aux battery for one arm operation (grasp, place or press)."""
        s = self.settings
        self.aux = max(0.0, self.aux - s.aux_per_arm_op * s.battery_scale)
