"""The survey measurement sheet, as CSV or XLSX, in and out (paper 3.1 used an Excel sheet).

Layout: one header row, then one row per measurement, with the columns `floor, from, to, dx,
dy, orientation` in any order and any letter case. `dx, dy` are the offset from the `from`
landmark to the `to` landmark in floor axes, metres (eq. 2); `orientation` is the installed
orientation of the `to` landmark, degrees (eq. 3; may be empty when not known). Row numbers
count the measurement rows under the header: row 1 is the first (spreadsheet row 2 when no
blank row comes before it), as the map editor's table numbers measurements (issue 19); blank
rows are skipped and not counted; the header row is row 0.

Two optional columns take the paper's raw readings (eq. 2: "dX, dY ... based on SGM
reading"): `frame` is `floor` (the default, also when the column is missing or the cell
empty) or `raw`; a raw row's `dx, dy` are as the StarGazer reads them in the axes of the
`from` landmark, and are turned into floor axes here by eq. 5 with that landmark's installed
orientation (`maps.frames.floor_offset`). That orientation is the `from_orientation` cell of the
row, else the `orientation` of a row whose `to` is that landmark. Every reader (the CLI,
the API) gets floor-axis measurements. Reading is all or nothing: any bad cell
raises SheetError listing every problem, and no rows are returned. A sheet over the caps of
`maps.limits` (size, rows, columns, the XLSX's unpacked size) raises FileRefused unread.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import pathlib
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from maps.frames import floor_offset
from maps.limits import MB, FileRefused, Limits
from maps.model import Building, Measurement

COLUMNS = ("floor", "from", "to", "dx", "dy", "orientation")
OPTIONAL_COLUMNS = ("frame", "from_orientation")
FRAMES = ("floor", "raw")


@dataclass(frozen=True, slots=True)
class SheetProblem:
    row: int  # 1 = the first row under the header; 0 = the header row or the whole file
    column: str  # column name, "" for the whole row
    message: str

    def __str__(self) -> str:
        if self.row:
            where = f"row {self.row}" + (f", column {self.column}" if self.column else "")
        else:
            where = f"header row, column {self.column}" if self.column else "sheet"
        return f"{where}: {self.message}"


class SheetError(ValueError):
    """The sheet cannot be read; `problems` names each bad row and column."""

    def __init__(self, problems: list[SheetProblem]) -> None:
        self.problems = problems
        super().__init__("; ".join(str(p) for p in problems))

    def __reduce__(self) -> tuple[type, tuple[list[SheetProblem]]]:
        return type(self), (self.problems,)


@dataclass(frozen=True, slots=True)
class SheetRow:
    row: int
    floor: int
    measurement: Measurement  # in floor axes (a raw reading is rotated when read)
    orientation: float | None  # installed orientation of the `to` landmark
    frame: str = "floor"  # what the sheet gave: "floor" axes or a "raw" StarGazer reading


def _header(cells: list[object]) -> tuple[dict[str, int], list[SheetProblem]]:
    names = [str(c).strip().lower() if c is not None else "" for c in cells]
    position = {name: k for k, name in enumerate(names) if name}
    missing = [c for c in COLUMNS if c not in position]
    problems = [SheetProblem(0, c, "column missing from the header row") for c in missing]
    return position, problems


def _integer(value: object) -> int:
    if isinstance(value, bool):
        raise ValueError
    if isinstance(value, int):
        return value
    number = float(str(value).strip())
    if not number.is_integer():
        raise ValueError
    return int(number)


def _number(value: object) -> float:
    if isinstance(value, bool):
        raise ValueError
    number = float(str(value).strip().replace(",", ".")) if isinstance(value, str) else float(value)  # type: ignore[arg-type]
    if not math.isfinite(number):
        raise ValueError
    return number


def _blank(value: object) -> bool:
    return value is None or (isinstance(value, str) and not value.strip())


def rows_from_cells(table: list[list[object]]) -> list[SheetRow]:
    """Rows from a table of cells whose first row is the header; raises SheetError."""
    if not table:
        raise SheetError([SheetProblem(0, "", "the sheet is empty; expected a header row")])
    position, problems = _header(table[0])
    if problems:
        raise SheetError(problems)
    rows: list[SheetRow] = []
    raw_orientation: dict[int, float | None] = {}
    number = 0  # blank rows are skipped and not counted, as the editor's table has none
    for cells in table[1:]:
        if all(_blank(c) for c in cells):
            continue
        number += 1

        def cell(name: str, cells: list[object] = cells) -> object:
            k = position.get(name)
            return cells[k] if k is not None and k < len(cells) else None

        values: dict[str, object] = {}
        for name, parse, kind in (
            ("floor", _integer, "an integer floor number"),
            ("from", _integer, "a landmark ID (integer)"),
            ("to", _integer, "a landmark ID (integer)"),
            ("dx", _number, "a number (metres)"),
            ("dy", _number, "a number (metres)"),
            ("orientation", _number, "a number (degrees) or empty"),
        ):
            raw = cell(name)
            if _blank(raw):
                if name == "orientation":
                    values[name] = None
                    continue
                problems.append(SheetProblem(number, name, f"empty; expected {kind}"))
                continue
            try:
                values[name] = parse(raw)
            except (TypeError, ValueError):
                problems.append(SheetProblem(number, name, f"{raw!r} is not {kind}"))
        frame = "floor" if _blank(cell("frame")) else str(cell("frame")).strip().lower()
        if frame not in FRAMES:
            problems.append(SheetProblem(number, "frame", f"{cell('frame')!r} is not floor or raw"))
        from_orientation: float | None = None
        if not _blank(cell("from_orientation")):
            try:
                from_orientation = _number(cell("from_orientation"))
            except (TypeError, ValueError):
                problems.append(SheetProblem(number, "from_orientation", "not a number (degrees)"))
        values["frame"], values["from_orientation"] = frame, from_orientation
        if any(p.row == number for p in problems):
            continue
        for name in ("from", "to"):
            if not 0 <= values[name] <= 65535:  # type: ignore[operator]
                problems.append(SheetProblem(number, name, "landmark ID out of 0..65535"))
        if values["from"] == values["to"]:
            problems.append(SheetProblem(number, "to", "a measurement needs two landmarks"))
        if any(p.row == number for p in problems):
            continue
        rows.append(
            SheetRow(
                row=number,
                floor=values["floor"],  # type: ignore[arg-type]
                measurement=Measurement(
                    from_id=values["from"],  # type: ignore[arg-type]
                    to_id=values["to"],  # type: ignore[arg-type]
                    dx=values["dx"],  # type: ignore[arg-type]
                    dy=values["dy"],  # type: ignore[arg-type]
                ),
                orientation=values["orientation"],  # type: ignore[arg-type]
                frame=frame,
            )
        )
        raw_orientation[number] = from_orientation  # type: ignore[assignment]
    if not problems:
        rows = _in_floor_axes(rows, raw_orientation, problems)
    if problems:
        raise SheetError(problems)
    return rows


def _in_floor_axes(
    rows: list[SheetRow], from_orientation: dict[int, float | None], problems: list[SheetProblem]
) -> list[SheetRow]:
    """Raw rows turned into floor axes (eq. 5 with the `from` landmark's orientation)."""
    installed = {
        (r.floor, r.measurement.to_id): r.orientation for r in rows if r.orientation is not None
    }
    out: list[SheetRow] = []
    for r in rows:
        if r.frame != "raw":
            out.append(r)
            continue
        m = r.measurement
        theta = from_orientation.get(r.row)
        if theta is None:
            theta = installed.get((r.floor, m.from_id))
        if theta is None:
            problems.append(
                SheetProblem(
                    r.row,
                    "from_orientation",
                    f"a raw reading needs the installed orientation of landmark {m.from_id}: "
                    "give it here or in a row whose `to` is that landmark",
                )
            )
            continue
        dx, dy = floor_offset(m.dx, m.dy, theta)
        moved = m.model_copy(update={"dx": round(dx, 6), "dy": round(dy, 6)})
        out.append(dataclasses.replace(r, measurement=moved))
    return out


def _too_big(title: str, rows: int | str, columns: int | str, limits: Limits) -> FileRefused:
    return FileRefused(
        f"sheet {title!r} is {rows} rows x {columns} columns; at most "
        f"{limits.max_sheet_rows} rows x {limits.max_sheet_columns} columns (delete the "
        "rows and columns outside the measurements)"
    )


def _bounded_rows(
    rows: Iterable[Sequence[object]], title: str, limits: Limits
) -> list[list[object]]:
    """The rows as lists, refusing the sheet at the first row or column over the caps."""
    table: list[list[object]] = []
    for number, cells in enumerate(rows, start=1):
        if number > limits.max_sheet_rows:
            raise _too_big(title, f"more than {limits.max_sheet_rows}", "?", limits)
        if len(cells) > limits.max_sheet_columns:
            raise _too_big(title, f"at least {number}", len(cells), limits)
        table.append(list(cells))
    return table


def _csv_table(content: bytes, limits: Limits) -> list[list[object]]:
    try:
        text = content.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        message = f"not UTF-8 text (byte {exc.start}); save the sheet as CSV UTF-8 or XLSX"
        raise SheetError([SheetProblem(0, "", message)]) from None
    try:
        return _bounded_rows(csv.reader(io.StringIO(text, newline="")), "CSV", limits)
    except csv.Error as exc:
        raise SheetError([SheetProblem(0, "", f"not a CSV sheet: {exc}")]) from None


def _check_zip(content: bytes, limits: Limits) -> None:
    """Refuse an XLSX whose zip holds too many files or unpacks too large, before parsing.

    A zip member's declared size bounds what zipfile (and so openpyxl) unpacks of it.
    """
    with zipfile.ZipFile(io.BytesIO(content)) as archive:
        members = archive.infolist()
        if len(members) > limits.max_xlsx_members:
            raise FileRefused(
                f"the workbook holds {len(members)} files; at most {limits.max_xlsx_members}"
            )
        unpacked = sum(m.file_size for m in members)
        if unpacked > limits.max_xlsx_uncompressed_bytes:
            raise FileRefused(
                f"the workbook unpacks to {unpacked / MB:.0f} MB; at most "
                f"{limits.max_xlsx_uncompressed_bytes // MB} MB"
            )


def _xlsx_table(content: bytes, limits: Limits) -> list[list[object]]:
    """The first worksheet's cell values (read-only mode: one row in memory at a time)."""
    import openpyxl

    _check_zip(content, limits)
    book = openpyxl.load_workbook(io.BytesIO(content), read_only=True, data_only=True)
    try:
        sheet = book.worksheets[0]
        declared_rows, declared_columns = sheet.max_row or 0, sheet.max_column or 0
        if declared_rows > limits.max_sheet_rows or declared_columns > limits.max_sheet_columns:
            raise _too_big(sheet.title, declared_rows, declared_columns, limits)
        # The declared size may be absent or wrong; without it each row is as long as its
        # last cell, and _bounded_rows checks every one.
        sheet.reset_dimensions()
        return _bounded_rows(sheet.iter_rows(values_only=True), sheet.title, limits)
    finally:
        book.close()


def read_sheet_bytes(content: bytes, filename: str, limits: Limits = Limits()) -> list[SheetRow]:
    """Rows of a sheet's bytes: XLSX when it is a zip or named .xlsx/.xlsm, else CSV.

    Raises SheetError (problems name rows and columns) or FileRefused (over the caps).
    """
    if len(content) > limits.max_file_bytes:
        raise FileRefused(f"the sheet is larger than {limits.max_file_bytes // MB} MB")
    suffix = pathlib.PurePath(filename).suffix.lower()
    if content.startswith(b"PK\x03\x04") or suffix in (".xlsx", ".xlsm"):
        try:
            table = _xlsx_table(content, limits)
        except (SheetError, FileRefused):
            raise
        except MemoryError:
            raise FileRefused("the workbook needs too much memory to read") from None
        except Exception as exc:  # openpyxl and zipfile raise many kinds for a broken file
            name = filename or "the file"
            raise SheetError([SheetProblem(0, "", f"cannot read {name} as XLSX: {exc}")]) from None
    else:
        table = _csv_table(content, limits)
    return rows_from_cells(table)


def read_sheet(path: str | pathlib.Path, limits: Limits = Limits()) -> list[SheetRow]:
    """Read a measurement sheet (.csv, or .xlsx: the first worksheet); raises SheetError."""
    path = pathlib.Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".xlsx", ".xlsm"):
        raise SheetError([SheetProblem(0, "", f"unknown sheet type {suffix!r}; use .csv or .xlsx")])
    try:
        with path.open("rb") as handle:
            content = handle.read(limits.max_file_bytes + 1)
    except OSError as exc:
        raise SheetError([SheetProblem(0, "", f"cannot read {path}: {exc}")]) from None
    return read_sheet_bytes(content, str(path), limits)


def rows_from_building(building: Building) -> list[SheetRow]:
    """The building's measurements as sheet rows (orientation of each `to` landmark)."""
    rows: list[SheetRow] = []
    for floor in building.floors:
        orientation = {lm.id: lm.orientation for lm in floor.landmarks}
        for m in floor.measurements:
            rows.append(SheetRow(len(rows) + 2, floor.number, m, orientation.get(m.to_id)))
    return rows


def write_sheet(rows: list[SheetRow], path: str | pathlib.Path) -> None:
    """Write rows in the sheet layout, as CSV or XLSX by the file's suffix."""
    path = pathlib.Path(path)
    table: list[list[object]] = [list(COLUMNS)]
    for r in rows:
        m = r.measurement
        table.append([r.floor, m.from_id, m.to_id, m.dx, m.dy, r.orientation])
    suffix = path.suffix.lower()
    if suffix == ".csv":
        with path.open("w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            for line in table:
                writer.writerow(["" if v is None else v for v in line])
    elif suffix == ".xlsx":
        import openpyxl

        book = openpyxl.Workbook()
        sheet = book.active
        sheet.title = "measurements"
        for line in table:
            sheet.append(line)
        book.save(path)
    else:
        raise SheetError([SheetProblem(0, "", f"unknown sheet type {suffix!r}; use .csv or .xlsx")])
