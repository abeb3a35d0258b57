"""Robot-assisted survey in the simulator (issue 21 item 8): robots at work read the offsets
between landmarks; `labfleet map refine` names a landmark moved 25 cm after the survey, and
nothing on an unmoved building.

Each robot runs in a world of its own (the small building has one charger), on the same
ceiling; their readings are pooled as the RRC pools them (maps.refine.PairBook).
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
import pathlib

import pytest

from maps.cli import main
from maps.io import save_building
from maps.model import Building
from maps.refine import PairBook, PairReading
from robot_agent import protocol as p
from robot_agent.sim.world import RobotSpec
from tests.sim.conftest import running_world
from tests.sim.fake_rrc import fake_rrc
from tests.sim.test_agent_navigation import (
    assign,
    ended,
    home_and_charging,
    idle,
    running_agent,
    with_far_station,
)

MOVED = 202  # floor 2, (2, 0): between the charger and station st2


async def readings_of(ceiling: Building, robot_map: Building, robot: str, jobs: int) -> PairBook:
    """Robot `robot` runs `jobs` jobs st2 -> far2 under `ceiling`, localizing on `robot_map`."""
    book = PairBook()
    spec = RobotSpec(robot, charger="ch_2a")
    async with contextlib.AsyncExitStack() as stack:
        world, info = await stack.enter_async_context(running_world([spec], building=ceiling))
        rrc = await stack.enter_async_context(fake_rrc(robot_map))
        await stack.enter_async_context(running_agent(rrc, info, robot))
        await idle(rrc)
        for job_id in range(1, jobs + 1):
            await rrc.send(assign(rrc, "st2", "far2", job_id=job_id))
            done = await rrc.wait_for(ended(job_id), timeout=60)
            assert done.kind == "finished", done
            await home_and_charging(world, robot)
        await asyncio.sleep(0.3)  # the last batch goes with the next state
        for message in rrc.of(p.SurveyReadings):
            assert message.map_version == 1
            readings = message.readings
            book.add_all(
                robot, (PairReading(r.floor, r.from_id, r.to_id, r.dx, r.dy) for r in readings)
            )
    return book


def pooled(ceiling: Building, robot_map: Building) -> PairBook:
    async def both() -> PairBook:
        book = PairBook()
        for robot in ("1A", "2B"):
            book.stats |= (await readings_of(ceiling, robot_map, robot, jobs=3)).stats
        return book

    return asyncio.run(both())


def refine(tmp_path: pathlib.Path, robot_map: Building, book: PairBook) -> tuple[int, list[str]]:
    save_building(robot_map, tmp_path / "map.yaml")
    readings = tmp_path / "readings.json"
    readings.write_text(json.dumps({"map_version": 1, "pairs": book.rows()}))
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["map", "refine", str(tmp_path / "map.yaml"), str(readings)])
    return code, out.getvalue().splitlines()


def test_refine_names_the_landmark_moved_25_cm_after_the_survey_and_no_other(
    tmp_path: pathlib.Path,
) -> None:
    surveyed = with_far_station(door_controller=False)
    ceiling = surveyed.model_copy(deep=True)
    moved = next(lm for lm in ceiling.floors[0].landmarks if lm.id == MOVED)
    moved.y += 0.25  # someone moved the landmark after the survey
    book = pooled(ceiling, surveyed)
    code, lines = refine(tmp_path, surveyed, book)
    assert code == 1, lines
    flagged = [line for line in lines if line.startswith("moved:")]
    assert len(flagged) == 1, lines
    assert flagged[0].startswith(f"moved: landmark {MOVED} (floor 2)"), lines
    assert not any(line.startswith("offset:") for line in lines), lines
    # The proposed position within 3 cm of where the landmark is now, (2.00, 0.25).
    proposed = flagged[0].split("proposed (")[1].split(")")[0]
    x, y = (float(v) for v in proposed.split(", "))
    assert (x, y) == (pytest.approx(2.0, abs=0.03), pytest.approx(0.25, abs=0.03))
    assert "by 2 robots (1A, 2B)" in flagged[0]


def test_refine_proposes_nothing_on_an_unmoved_building(tmp_path: pathlib.Path) -> None:
    building = with_far_station(door_controller=False)
    book = pooled(building, building)
    # The robots did read offsets, enough of them per pair for refine to judge them.
    per_pair: dict[tuple[int, int], int] = {}
    for s in book.stats.values():
        per_pair[(s.from_id, s.to_id)] = per_pair.get((s.from_id, s.to_id), 0) + s.n
    assert sum(n >= 10 for n in per_pair.values()) >= 3, per_pair
    code, lines = refine(tmp_path, building, book)
    assert code == 0, lines
    assert lines[-1] == "no suggestion: every pair agrees with the map within 5 cm"
