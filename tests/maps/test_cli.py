"""`labfleet map ...` commands."""

from __future__ import annotations

import json
import pathlib

import pytest

from maps.cli import main
from maps.generate import celisca_building
from maps.io import default_building_path, dump_building_yaml, load_building

SAMPLE = str(default_building_path())


def test_validate_ok(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["map", "validate", SAMPLE]) == 0
    assert "ok (2 floors" in capsys.readouterr().out


def test_validate_prints_each_problem_and_exits_1(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    building = celisca_building()
    building.floors[1].landmarks[0].id = 2101
    building.elevators[0].cabin_landmark_clearance = 0.9
    path = tmp_path / "broken.yaml"
    path.write_text(dump_building_yaml(building))
    assert main(["map", "validate", str(path)]) == 1
    out = capsys.readouterr().out.splitlines()
    assert f"{path}: floor 3 / landmark 2101: landmark ID 2101 is also used on floor 2" in out
    assert any("elevator E1: cabin landmark 1001 is 0.9 m" in line for line in out)


def test_validate_unparsable_file(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\nfloors: []\n")
    assert main(["map", "validate", str(path)]) == 1
    assert "floors" in capsys.readouterr().err


def test_locate_prints_the_pose(capsys: pytest.CaptureFixture[str]) -> None:
    # landmark 2106 at floor-2 (8, 0), orientation 90, floor reference (10, 5)
    assert main(["map", "locate", "--map", SAMPLE, "~^I2106|+90.00|+10.00|-5.00|240.00`"]) == 0
    pose = json.loads(capsys.readouterr().out)
    assert set(pose) == {"x", "y", "theta", "floor", "landmark", "inferred", "unknown_landmark"}
    assert pose["x"] == pytest.approx(10 + 8 - 0.05)
    assert pose["y"] == pytest.approx(5 + 0 - 0.10)
    assert (pose["theta"], pose["floor"], pose["landmark"], pose["inferred"]) == (0, 2, 2106, False)


def test_locate_cabin_needs_the_floor(capsys: pytest.CaptureFixture[str]) -> None:
    line = "~^I1001|+90.00|+0.00|+0.00|130.00`"
    assert main(["map", "locate", "--map", SAMPLE, line]) == 1
    assert main(["map", "locate", "--map", SAMPLE, "--floor", "3", line]) == 0
    pose = json.loads(capsys.readouterr().out)
    assert (pose["x"], pose["y"], pose["floor"]) == (36.5, 5.0, 3)


def test_locate_garbage_exits_1(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["map", "locate", "--map", SAMPLE, "hello"]) == 1
    assert "garbage" in capsys.readouterr().err


def test_stats_prints_table_1(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["map", "stats", SAMPLE]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[:5] == ["floor", "2", "8", "56", "5"]
    assert lines[-1].split()[:4] == ["building", "12", "132", "9"]


def test_export_then_survey_rebuilds_the_landmarks(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sheet, out = tmp_path / "m.xlsx", tmp_path / "surveyed.yaml"
    assert main(["map", "export", SAMPLE, "--out", str(sheet)]) == 0
    assert main(["map", "survey", str(sheet), "--out", str(out), "--map", SAMPLE]) == 0
    text = capsys.readouterr().out
    assert "floor 2: 25 landmarks from 24 measurements, origin 2101" in text
    assert "row 1: 2101 -> 2102 residual 0.00 cm" in text  # row 1: the first under the header
    original, surveyed = load_building(SAMPLE), load_building(out)
    for a, b in zip(original.floors, surveyed.floors, strict=True):
        before = sorted(a.landmarks, key=lambda lm: lm.id)
        after = sorted(b.landmarks, key=lambda lm: lm.id)
        assert [lm.id for lm in after] == [lm.id for lm in before]
        for la, lb in zip(before, after, strict=True):
            assert (lb.x, lb.y) == pytest.approx((la.x, la.y), abs=1e-6)
            assert lb.orientation == la.orientation
    assert surveyed.elevators == original.elevators


def test_survey_flags_an_outlier_and_exits_1(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sheet = tmp_path / "m.csv"
    sheet.write_text(
        "floor,from,to,dx,dy,orientation\n"
        "1,1,2,2.0,0,90\n1,2,3,0,2.0,180\n1,3,4,-2.0,0,-90\n1,4,1,0,-2.0,0\n"
        "1,1,3,2.0,2.0,180\n1,2,4,-2.0,2.5,-90\n"
    )
    out = tmp_path / "s.yaml"
    assert main(["map", "survey", str(sheet), "--out", str(out)]) == 1
    text = capsys.readouterr().out
    (flagged,) = [line for line in text.splitlines() if "OUTLIER" in line]
    assert flagged.strip().startswith("row 6: 2 -> 4")
    assert load_building(out).floors[0].origin_landmark == 1


def test_schema_command_writes_json(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "schema.json"
    assert main(["map", "schema", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["title"] == "Building"


# ------------------------------------------------------------ refused files (exit 2)


def test_validate_refuses_yaml_aliases_and_exits_2(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tests.bombs import yaml_anchor_bomb

    path = tmp_path / "bomb.yaml"
    path.write_bytes(yaml_anchor_bomb())
    assert main(["map", "validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"refused: {path}: line 4: YAML aliases are not allowed (*L)" in err


def test_survey_refuses_a_sheet_over_the_caps_and_exits_2(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tests.bombs import xlsx_far_cell, xlsx_zip_bomb

    far, bomb = tmp_path / "far.xlsx", tmp_path / "bomb.xlsx"
    far.write_bytes(xlsx_far_cell())
    bomb.write_bytes(xlsx_zip_bomb())
    assert main(["map", "survey", str(far), "--out", str(tmp_path / "out.yaml")]) == 2
    assert "sheet 'Floor 2' is 5000 rows x 16384 columns; at most" in capsys.readouterr().err
    assert main(["map", "survey", str(bomb), "--out", str(tmp_path / "out.yaml")]) == 2
    assert "the workbook unpacks to 86 MB; at most 32 MB" in capsys.readouterr().err
    assert not (tmp_path / "out.yaml").exists()


def test_time_limit_comes_from_the_environment(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("LABFLEET_MAP_TIME_LIMIT_S", "0.001")
    assert main(["map", "stats", SAMPLE]) == 2
    assert "reading the file took longer than 0.001 s" in capsys.readouterr().err
