"""Robot-assisted survey suggestions (maps.refine) on hand-made readings."""

from __future__ import annotations

import itertools
import json
import pathlib
import statistics

import pytest

from maps.cli import main
from maps.index import BuildingIndex
from maps.io import save_building
from maps.model import Building, Floor, Landmark
from maps.refine import PairBook, PairReading, PairStats, suggest


def line_of_landmarks() -> Building:
    """Floor 2: landmarks 201..205 every 2 m along x (floor reference (10, 5))."""
    return Building(
        name="line",
        floors=[
            Floor(
                number=2,
                reference={"x": 10.0, "y": 5.0},
                landmarks=[Landmark(id=200 + k, x=2.0 * (k - 1), y=0.0) for k in range(1, 6)],
            )
        ],
    )


def readings_of(true: dict[int, tuple[float, float]], robots: list[str], n: int) -> PairBook:
    """n readings per robot of each neighbour pair, offsets of the `true` positions +- 1 cm."""
    book = PairBook()
    ids = sorted(true)
    for robot in robots:
        for a, b in itertools.pairwise(ids):
            for k in range(n):
                wobble = 0.01 if k % 2 else -0.01
                dx = true[b][0] - true[a][0] + wobble
                dy = true[b][1] - true[a][1] - wobble
                # Half of them driven the other way round (b -> a).
                if k % 3 == 0:
                    book.add(robot, PairReading(2, b, a, -dx, -dy))
                else:
                    book.add(robot, PairReading(2, a, b, dx, dy))
    return book


def mapped() -> dict[int, tuple[float, float]]:
    return {lm.id: (lm.x, lm.y) for lm in line_of_landmarks().floors[0].landmarks}


def test_pair_stats_are_the_sample_mean_and_sd_whatever_the_direction() -> None:
    book = PairBook()
    values = [(2.0, 0.1), (2.2, -0.1), (1.9, 0.0), (2.1, 0.05)]
    for k, (dx, dy) in enumerate(values):
        reading = PairReading(2, 201, 202, dx, dy) if k % 2 else PairReading(2, 202, 201, -dx, -dy)
        book.add("1A", reading)
    (stats,) = book.stats.values()
    assert (stats.from_id, stats.to_id, stats.n) == (201, 202, 4)
    assert stats.mean_dx == pytest.approx(statistics.mean(v[0] for v in values))
    assert stats.sd_dx == pytest.approx(statistics.stdev(v[0] for v in values))
    assert stats.sd_dy == pytest.approx(statistics.stdev(v[1] for v in values))
    again = PairStats.from_dict(stats.as_dict())
    assert (again.n, again.m2_dx) == (stats.n, pytest.approx(stats.m2_dx))


def test_a_landmark_moved_25_cm_is_named_alone_with_its_new_position() -> None:
    true = mapped() | {203: (4.0, 0.25)}
    book = readings_of(true, ["1A", "2B"], n=6)
    found = suggest(BuildingIndex(line_of_landmarks()), book.stats.values())
    assert [m.landmark_id for m in found.moved] == [203]
    moved = found.moved[0]
    assert (moved.x, moved.y) == (pytest.approx(4.0, abs=0.01), pytest.approx(0.25, abs=0.01))
    assert (moved.n, moved.robots, moved.neighbours) == (24, ("1A", "2B"), (202, 204))
    assert found.offsets == []  # the pairs with 203 are explained by the move


def test_an_unmoved_building_gives_no_suggestion() -> None:
    book = readings_of(mapped(), ["1A", "2B"], n=6)
    found = suggest(BuildingIndex(line_of_landmarks()), book.stats.values())
    assert found.moved == [] and found.offsets == []


def test_one_robot_is_not_enough_for_a_move_but_its_offsets_are_proposed() -> None:
    true = mapped() | {203: (4.0, 0.25)}
    book = readings_of(true, ["1A"], n=12)
    found = suggest(BuildingIndex(line_of_landmarks()), book.stats.values())
    assert found.moved == []
    assert [(o.from_id, o.to_id) for o in found.offsets] == [(202, 203), (203, 204)]
    first = found.offsets[0]
    assert (first.map_dx, first.map_dy) == (2.0, 0.0)
    assert first.evidence.mean_dy == pytest.approx(0.25, abs=0.01)
    assert first.evidence.n == 12 and first.disagreement_m == pytest.approx(0.25, abs=0.01)


def test_too_few_readings_propose_nothing() -> None:
    true = mapped() | {203: (4.0, 0.25)}
    book = readings_of(true, ["1A", "2B"], n=2)  # 8 readings of 203, 10 needed
    found = suggest(BuildingIndex(line_of_landmarks()), book.stats.values())
    assert found.moved == [] and found.offsets == []


def test_cli_refine_prints_the_moved_landmark_and_exits_1(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    save_building(line_of_landmarks(), tmp_path / "map.yaml")
    book = readings_of(mapped() | {203: (4.0, 0.25)}, ["1A", "2B"], n=6)
    readings = tmp_path / "readings.json"
    readings.write_text(json.dumps({"map_version": 3, "pairs": book.rows()}))
    assert main(["map", "refine", str(tmp_path / "map.yaml"), str(readings)]) == 1
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "8 pair statistics, 48 readings (map version 3)"
    assert out[1].startswith(
        "moved: landmark 203 (floor 2) map (4.000, 0.000) -> proposed (4.000, 0.250), 25.0 cm, "
        "from 24 readings by 2 robots (1A, 2B) against landmarks 202, 204"
    )
    assert len(out) == 2
    unmoved = tmp_path / "unmoved.json"
    unmoved.write_text(json.dumps({"pairs": readings_of(mapped(), ["1A", "2B"], 6).rows()}))
    assert main(["map", "refine", str(tmp_path / "map.yaml"), str(unmoved)]) == 0
    assert "no suggestion" in capsys.readouterr().out


def test_cli_refine_needs_one_source_of_readings(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    save_building(line_of_landmarks(), tmp_path / "map.yaml")
    assert main(["map", "refine", str(tmp_path / "map.yaml")]) == 2
    assert "give a readings file or --server URL" in capsys.readouterr().err
    monkeypatch.delenv("LABFLEET_TOKEN", raising=False)
    server = ["--server", "http://127.0.0.1:9"]
    assert main(["map", "refine", str(tmp_path / "map.yaml"), *server]) == 2
    assert "set LABFLEET_TOKEN" in capsys.readouterr().err
