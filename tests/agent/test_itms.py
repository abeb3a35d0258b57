"""The ITMS (paper 3.3.1-3.3.2) with a fake RMC: phases, doors ahead, docking, cancel."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest

from maps.index import BuildingIndex
from maps.model import Building, Station
from robot_agent.itms import ElevatorRide, JobContext, MapContext, Transport
from robot_agent.leases import Claim
from robot_agent.settings import AgentSettings
from tests.agent.fake_rmc import FakeRmc, navigator, settings
from tests.sim.conftest import small_building


def run(coro):
    return asyncio.run(coro)


def with_far_station() -> Building:
    """The small building with station `far2` at x = 10 on floor 2, past door D2 (x = 8)."""
    building = small_building()
    floor = building.floors[0]
    next(n for n in floor.nodes if n.id == "k2c").kind = "station"
    floor.stations.append(Station(id="far2", name="Far bench", node="k2c", heading=0.0))
    return building


class NoLeases:
    held: str | None = None

    async def acquire(self, claim: Claim, wait_s: float) -> None:
        raise AssertionError("a single-floor job asks for no elevator")

    async def release(self, elevator_id: str) -> None:
        raise AssertionError("a single-floor job releases no elevator")


class Job:
    """A Transport from st2 to far2 on the fake RMC, with its events recorded."""

    def __init__(self, rmc: FakeRmc, agent_settings: AgentSettings | None = None) -> None:
        self.rmc = rmc
        self.events: list[dict[str, Any]] = []
        self.on_event = lambda event: None
        ctx = MapContext.of(1, rmc.index)
        self.context = JobContext(
            job_id=7,
            map=ctx,
            nav=navigator(rmc, agent_settings),
            rmc=rmc,  # type: ignore[arg-type]
            settings=agent_settings or settings(),
            elevator=ElevatorRide(),
            leases=NoLeases(),
            charger="ch_2a",
            emit=self.emit,
            battery_percent=self.battery,
        )
        self.transport = Transport(self.context, "st2", "far2")

    async def run(self) -> None:
        """Localize (as the agent does when the map arrives), then run the job."""
        await self.context.nav.fix()
        await self.transport.run()

    async def emit(self, **event: Any) -> None:
        self.events.append(event)
        self.on_event(event)

    async def battery(self) -> float:
        return 90.0

    def kinds(self) -> list[tuple[str, str | None]]:
        return [
            (e["kind"], e.get("phase") if e["kind"] == "phase" else e.get("reason"))
            for e in self.events
        ]


def fake(**kw: Any) -> FakeRmc:
    rmc = FakeRmc(BuildingIndex(with_far_station()), charging_at=(0.0, 0.0), **kw)
    rmc.door_x = 8.0  # D2, halfway between k2b (6, 0) and k2c (10, 0)
    return rmc


def test_a_job_runs_its_phases_grasps_places_and_docks_backwards_with_current() -> None:
    async def scenario() -> None:
        rmc = fake()
        job = Job(rmc)
        await job.run()
        assert job.kinds() == [
            ("started", None),
            ("phase", "to_source"),
            ("phase", "grasping"),
            ("phase", "to_destination"),
            ("phase", "placing"),
            ("phase", "to_charger"),
            ("phase", "docking"),
            ("finished", None),
        ]
        assert [n for n in rmc.names() if n in ("grasp", "place")] == ["grasp", "place"]
        assert rmc.placed_at[0] == pytest.approx((10.0, 0.0), abs=0.02)
        assert rmc.charging and abs(rmc.theta) < 2.0  # facing ch_2a's heading 0
        docking = rmc.calls[-10:]
        assert any(name == "move" and args[0] < 0 for name, args in docking)  # reversed in

    run(scenario())


def test_a_door_that_opens_late_is_waited_for_at_the_approach_point() -> None:
    async def scenario() -> None:
        waited_at: list[float] = []
        opened_at: list[float] = []

        def door_open(rmc: FakeRmc) -> bool:
            if not opened_at:  # the door opens 3 s after the robot first looks at it
                opened_at.append(rmc.now + 3.0)
                waited_at.append(rmc.x)
            return rmc.now >= opened_at[0]

        rmc = fake()
        rmc.door_open = door_open
        job = Job(rmc)
        await job.run()
        assert job.events[-1]["kind"] == "finished"
        assert rmc.bumps == 0
        # It looked (sonar) from 1.5 m before the door centre at x = 8.
        assert waited_at[0] == pytest.approx(6.5, abs=0.13)

    run(scenario())


def test_a_door_that_stays_shut_is_door_failure_and_the_robot_goes_home_with_the_plate_back():
    async def scenario() -> None:
        rmc = fake()
        rmc.door_open = lambda _rmc: False
        job = Job(rmc, settings(door_tries=2, door_open_timeout_s=1.0))
        await job.run()
        final = job.events[-1]
        assert (final["kind"], final["reason"]) == ("failed", "door_failure")
        assert final["detail"] == "door D2 stayed shut: 2 tries of 1 s"
        assert rmc.bumps == 0 and rmc.charging
        assert rmc.placed_at[0] == pytest.approx((4.0, 0.0), abs=0.02)  # back on st2

    run(scenario())


def test_no_charging_current_after_docking_is_docking_failure() -> None:
    async def scenario() -> None:
        rmc = fake(charger_gives_current=False)
        job = Job(rmc)
        await job.run()
        problems = [e for e in job.events if e["kind"] == "problem"]
        assert [p["reason"] for p in problems] == ["docking_failure"]
        assert "no charging current on ch_2a after 2 dockings (1 s each)" in problems[0]["detail"]

    run(scenario())


def test_a_cancel_on_the_way_stops_at_the_next_step_and_the_robot_goes_home() -> None:
    async def scenario() -> None:
        rmc = fake()
        job = Job(rmc)

        def cancel_when_grasped(event: dict[str, Any]) -> None:
            if event.get("phase") == "to_destination":
                job.context.stop.request()

        job.on_event = cancel_when_grasped
        await job.run()
        assert job.events[-1]["kind"] == "cancelled"
        # The plate went back to st2 before the robot drove home (3.3.2 e-f).
        assert rmc.placed_at == [pytest.approx((4.0, 0.0), abs=0.02)]
        assert rmc.charging

    run(scenario())


def test_doors_by_stretch_and_the_approach_point_are_hand_worked_values() -> None:
    from robot_agent.doors import approach_point, doors_by_stretch

    doors = doors_by_stretch(BuildingIndex(with_far_station()))
    d2 = doors[(2, frozenset(("k2b", "k2c")))]
    d3 = doors[(3, frozenset(("k3b", "k3c")))]
    assert (d2.door.id, d2.centre) == ("D2", (8.0, 0.0))  # halfway from (6, 0) to (10, 0)
    assert (d3.door.id, d3.centre) == ("D3", (108.0, 0.0))  # floor 3's reference is (100, 0)
    assert approach_point((6.0, 0.0), (8.0, 0.0), 1.5) == (6.5, 0.0)
    assert approach_point((8.0, 6.0), (8.0, 0.0), 1.5) == (8.0, 1.5)
    assert approach_point((7.0, 0.0), (8.0, 0.0), 1.5) == (7.0, 0.0)  # nearer: wait there
