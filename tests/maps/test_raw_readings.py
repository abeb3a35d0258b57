"""Eq. 2 from raw StarGazer readings (issue 21 item 7): a `frame` column says which rows are
raw; those are rotated into floor axes by eq. 5 with the `from` landmark's orientation."""

from __future__ import annotations

import pathlib

import pytest

from maps.cli import main
from maps.frames import floor_offset
from maps.io import load_building
from maps.sheets import SheetError, read_sheet


@pytest.mark.parametrize(
    ("raw", "installed", "floor_axes"),
    [
        ((1.0, 2.0), 0.0, (1.0, 2.0)),
        ((1.0, 2.0), 90.0, (2.0, -1.0)),  # paper's table: x_SGO = y_SG, y_SGO = -x_SG
        ((1.0, 2.0), 180.0, (-1.0, -2.0)),
        ((1.0, 2.0), -90.0, (-2.0, 1.0)),  # x_SGO = -y_SG, y_SGO = x_SG
        ((1.0, 0.0), 30.0, (0.8660254, -0.5)),
    ],
)
def test_floor_offset_is_eq_5(
    raw: tuple[float, float], installed: float, floor_axes: tuple[float, float]
) -> None:
    assert floor_offset(*raw, installed) == pytest.approx(floor_axes)


DOC_SHEET = """floor,from,to,dx,dy,orientation,frame,from_orientation
2,2101,2102,1.5,0.0,90,floor,
2,2102,2103,0.0,1.5,180,raw,
2,2103,2104,-1.5,0.0,0,raw,180
"""


def test_raw_rows_of_the_documented_sheet_read_as_floor_axes(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "sheet.csv"
    path.write_text(DOC_SHEET)
    rows = read_sheet(path)
    assert [(r.frame, r.measurement.dx, r.measurement.dy) for r in rows] == [
        ("floor", 1.5, 0.0),
        ("raw", 1.5, 0.0),  # 2102 is installed at 90 (row 1's orientation)
        ("raw", 1.5, 0.0),  # from_orientation 180
    ]


def test_a_sheet_without_the_frame_columns_is_floor_axes(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "sheet.csv"
    path.write_text("floor,from,to,dx,dy,orientation\n2,1,2,0.0,1.5,90\n")
    (row,) = read_sheet(path)
    assert (row.frame, row.measurement.dx, row.measurement.dy) == ("floor", 0.0, 1.5)


def test_a_raw_row_whose_from_orientation_is_unknown_is_named(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "sheet.csv"
    path.write_text(
        "floor,from,to,dx,dy,orientation,frame\n2,1,2,1.0,0.0,90,raw\n2,1,3,1,0,,bogus\n"
    )
    with pytest.raises(SheetError) as refused:
        read_sheet(path)
    assert [str(p) for p in refused.value.problems] == [
        "row 2, column frame: 'bogus' is not floor or raw",
    ]
    path.write_text("floor,from,to,dx,dy,orientation,frame\n2,1,2,1.0,0.0,90,raw\n")
    with pytest.raises(SheetError) as refused:
        read_sheet(path)
    assert [str(p) for p in refused.value.problems] == [
        "row 1, column from_orientation: a raw reading needs the installed orientation of "
        "landmark 1: give it here or in a row whose `to` is that landmark"
    ]


def test_survey_of_raw_readings_gives_the_positions_of_the_floor_axes_sheet(
    tmp_path: pathlib.Path,
) -> None:
    raw = tmp_path / "raw.csv"
    raw.write_text(DOC_SHEET)
    floor = tmp_path / "floor.csv"
    floor.write_text(
        "floor,from,to,dx,dy,orientation\n2,2101,2102,1.5,0,90\n2,2102,2103,1.5,0,180\n"
        "2,2103,2104,1.5,0,0\n"
    )
    for sheet in (raw, floor):
        assert (
            main(["map", "survey", str(sheet), "--out", str(tmp_path / f"{sheet.stem}.yaml")]) == 0
        )
    solved = [load_building(tmp_path / f"{name}.yaml") for name in ("raw", "floor")]
    positions = [
        [(lm.id, lm.x, lm.y, lm.orientation) for lm in b.floors[0].landmarks] for b in solved
    ]
    assert positions[0] == positions[1]
    assert [(x, y) for _, x, y, _ in positions[0]] == [(0, 0), (1.5, 0), (3.0, 0), (4.5, 0)]
