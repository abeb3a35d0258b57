"""Measurement sheets in CSV and XLSX (3.1's Excel sheet)."""

from __future__ import annotations

import pathlib

import openpyxl
import pytest

from maps.generate import celisca_building
from maps.sheets import SheetError, SheetProblem, read_sheet, rows_from_building, write_sheet


def test_csv_with_reordered_mixed_case_columns(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "m.csv"
    path.write_text(
        "To,FROM,floor,dy,dx,Orientation\n2102,2101,2,0.0,1.5,90\n\n2103,2102,2,0,1.5,\n"
    )
    rows = read_sheet(path)
    assert [(r.row, r.floor, r.measurement.from_id, r.measurement.to_id) for r in rows] == [
        (1, 2, 2101, 2102),  # measurement rows count from 1 under the header, as the
        (2, 2, 2102, 2103),  # editor's table does; the blank row is not counted
    ]
    assert rows[0].measurement.dx == 1.5 and rows[0].orientation == 90.0
    assert rows[1].orientation is None


def test_xlsx_with_one_bad_row_names_that_row_and_returns_nothing(tmp_path: pathlib.Path) -> None:
    book = openpyxl.Workbook()
    sheet = book.active
    sheet.append(["floor", "from", "to", "dx", "dy", "orientation"])
    sheet.append([2, 2101, 2102, 1.5, 0.0, 90])
    sheet.append([2, 2102, 2103, "1,5 m", 0.0, 180])
    sheet.append([2, 2103, 2104, 1.667, 0.0, -90])
    path = tmp_path / "m.xlsx"
    book.save(path)
    with pytest.raises(SheetError) as caught:
        read_sheet(path)
    assert caught.value.problems == [SheetProblem(2, "dx", "'1,5 m' is not a number (metres)")]


def test_every_problem_is_listed(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "m.csv"
    path.write_text("floor,from,to,dx,dy,orientation\nx,1,2,0,0,0\n2,1,1,0,0,0\n2,1,2.5,,0,0\n")
    with pytest.raises(SheetError) as caught:
        read_sheet(path)
    assert [(p.row, p.column) for p in caught.value.problems] == [
        (1, "floor"),
        (2, "to"),
        (3, "to"),
        (3, "dx"),
    ]


def test_missing_column_in_header(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "m.csv"
    path.write_text("floor,from,to,dx,orientation\n2,1,2,0,0\n")
    with pytest.raises(SheetError) as caught:
        read_sheet(path)
    assert caught.value.problems == [SheetProblem(0, "dy", "column missing from the header row")]


@pytest.mark.parametrize("suffix", [".csv", ".xlsx"])
def test_export_then_import_round_trips(tmp_path: pathlib.Path, suffix: str) -> None:
    rows = rows_from_building(celisca_building())
    path = tmp_path / f"m{suffix}"
    write_sheet(rows, path)
    again = read_sheet(path)
    assert [(r.floor, r.measurement, r.orientation) for r in again] == [
        (r.floor, r.measurement, r.orientation) for r in rows
    ]


def test_unknown_suffix(tmp_path: pathlib.Path) -> None:
    with pytest.raises(SheetError, match="unknown sheet type"):
        read_sheet(tmp_path / "m.ods")
