"""The elevator handler (paper 3.4) with a fake RMC and a fake button finder."""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np
import pytest

from maps.index import BuildingIndex
from maps.routing import RideLeg
from robot_agent.elevator import ElevatorHandler, backoff_m, camera_depth
from robot_agent.itms import JobContext, MapContext, Problem
from robot_agent.leases import Claim
from robot_agent.vision.settings import DEFAULT_CAMERA_TO_ARM
from tests.agent.fake_rmc import FakeRmc, navigator, settings
from tests.sim.conftest import small_building

CAMERA_TO_ARM = np.asarray(DEFAULT_CAMERA_TO_ARM, dtype=float)


def run(coro):
    return asyncio.run(coro)


def seen_at(depth_m: float) -> tuple[float, float, float]:
    """The arm-frame point the camera sees straight ahead at `depth_m`."""
    x, y, z, _ = CAMERA_TO_ARM @ np.array([0.0, 0.0, depth_m, 1.0])
    return float(x), float(y), float(z)


class RecordingLeases:
    def __init__(self) -> None:
        self.log: list[tuple[str, str]] = []
        self.held: str | None = None

    async def acquire(self, claim: Claim, wait_s: float) -> None:
        self.log.append(("acquire", claim.elevator_id))
        self.held = claim.elevator_id

    async def release(self, elevator_id: str) -> None:
        self.log.append(("release", elevator_id))
        self.held = None


def job_at_entry(rmc: FakeRmc, leases: RecordingLeases | None = None) -> JobContext:
    handler = ElevatorHandler(find=lambda *_: None, camera_to_arm=lambda: CAMERA_TO_ARM)
    return JobContext(
        job_id=3,
        map=MapContext.of(1, rmc.index),
        nav=navigator(rmc),
        rmc=rmc,  # type: ignore[arg-type]
        settings=settings(),
        elevator=handler,
        leases=leases or RecordingLeases(),
        charger="ch_2a",
    )


def test_camera_depth_inverts_the_calibration() -> None:
    assert camera_depth(seen_at(0.35), CAMERA_TO_ARM) == pytest.approx(0.35)
    # The default mount looks along the arm's x axis from 0.20 m: depth = x - 0.20.
    assert camera_depth((0.9, -0.65, 1.1), CAMERA_TO_ARM) == pytest.approx(0.70)


def test_a_button_seen_nearer_than_0_5_m_is_not_pressed_the_robot_backs_off_and_looks_again():
    async def scenario() -> None:
        rmc = FakeRmc(BuildingIndex(small_building()), x=6.0, y=2.0, theta=90.0)
        job = job_at_entry(rmc)
        sightings = iter([seen_at(0.35), seen_at(0.54)])
        handler = ElevatorHandler(
            find=lambda *_: next(sightings), camera_to_arm=lambda: CAMERA_TO_ARM
        )
        reports: list[dict[str, Any]] = []

        async def report(phase: str, detail: str = "") -> None:
            reports.append({"phase": phase, "detail": detail})

        await job.nav.fix()
        assert await handler._press(job, "entry", None, report)
        kinds = [(name, args) for name, args in rmc.calls if name in ("move", "press")]
        assert kinds[0] == ("move", (pytest.approx(-0.19),))  # 0.50 + 0.04 - 0.35
        assert kinds[1] == ("press", pytest.approx(seen_at(0.54)))
        assert len(kinds) == 2  # never pressed on the 0.35 m XYZ
        assert reports == [
            {
                "phase": "elevator_entry",
                "detail": "entry button: depth 0.350 m is below the 0.500 m the depth sensor "
                "needs; backing off 0.19 m and looking again",
            }
        ]

    run(scenario())


def test_the_back_off_keeps_a_button_beside_the_robot_within_the_arms_reach() -> None:
    # Straight ahead: to 0.04 m beyond the 0.5 m minimum (0.50 + 0.04 - 0.35).
    assert backoff_m((0.55, 0.0, 1.1), 0.35, 0.5, 0.04, 1.0) == pytest.approx(0.19)
    # 0.676 m to the side the 1.0 m reach ends at x = sqrt(1 - 0.676^2) = 0.7369: from
    # x = 0.68 the robot may back off 0.0569 m and must (depth 0.476) 0.024 m; 0.064 m would
    # leave the button out of reach, so it backs off to the middle, 0.0405 m.
    assert backoff_m((0.68, -0.676, 1.1), 0.476, 0.5, 0.04, 1.0) == pytest.approx(0.04045, abs=1e-4)
    # No distance serves both (0.0069 m of room, 0.024 m needed): the usual back-off.
    assert backoff_m((0.73, -0.676, 1.1), 0.476, 0.5, 0.04, 1.0) == pytest.approx(0.064)


def test_a_button_always_too_near_is_not_pressed_at_all() -> None:
    async def scenario() -> None:
        rmc = FakeRmc(BuildingIndex(small_building()), x=6.0, y=2.0, theta=90.0)
        job = job_at_entry(rmc)
        handler = ElevatorHandler(
            find=lambda *_: seen_at(0.30), camera_to_arm=lambda: CAMERA_TO_ARM
        )
        await job.nav.fix()
        assert not await handler._press(job, "entry", None, None)
        assert "press" not in rmc.names()

    run(scenario())


def test_a_ride_whose_door_never_opens_fails_outside_the_car_and_releases_the_lease() -> None:
    async def scenario() -> None:
        rmc = FakeRmc(BuildingIndex(small_building()), x=6.0, y=1.9, theta=90.0)
        rmc.sonar_m = lambda _rmc: 0.45  # the car's door stays shut
        leases = RecordingLeases()
        job = job_at_entry(rmc, leases)
        await job.nav.fix()
        reports: list[str] = []

        async def report(phase: str, detail: str = "") -> None:
            reports.append(phase)

        with pytest.raises(Problem) as failed:
            await job.elevator.ride(
                RideLeg("E1", 2, 3), job, report, (6.0, 2.0), (6.0, 3.5), (106.0, 2.0)
            )
        assert failed.value.reason == "elevator_failure"
        assert "did not open" in failed.value.detail
        assert leases.log == [("acquire", "E1"), ("release", "E1")]
        assert rmc.y < 2.1  # it never drove towards the cabin
        assert rmc.names().count("camera") == 3  # three looks for the entry button (3.4)

    run(scenario())
