"""`labfleet map ...`: validate, locate, survey, refine, stats, export and schema for map files.

Exit codes: 0 success; 1 the map, sheet or line has problems (each printed); 2 usage, or a
file refused unread (over a cap of `maps.limits`, e.g. YAML aliases; the message names it).
Map files and sheets are read in a worker with a time and memory limit (`maps.safe_load`);
`LABFLEET_MAP_*` environment variables change the limits.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import pathlib
import sys
import urllib.request
from collections import defaultdict
from collections.abc import Callable

from maps.index import BuildingIndex
from maps.io import MapFileError, save_building
from maps.limits import FileRefused, Limits
from maps.model import Building, Floor
from maps.safe_load import load_building_file, read_sheet_file
from maps.schema import write_building_json_schema
from maps.sheets import SheetError, SheetRow, rows_from_building, write_sheet
from maps.stats import format_path_counts, path_counts
from maps.survey import SolvedFloor, SurveyError, apply_survey, survey_floor
from maps.validation import DEFAULT_COVERAGE_RADIUS_M, validate


class Refused(Exception):
    """A file refused unread: the command exits 2 (see `main`)."""


def _load(path: str) -> Building | None:
    """The map file's building, or None with each problem printed; raises Refused."""
    try:
        return load_building_file(path, Limits.from_env())
    except FileRefused as exc:
        raise Refused(f"{path}: {exc}") from None
    except MapFileError as exc:
        for problem in exc.problems:
            print(problem, file=sys.stderr)
        return None


def _read_sheet(path: str) -> list[SheetRow]:
    try:
        return read_sheet_file(path, Limits.from_env())
    except FileRefused as exc:
        raise Refused(f"{path}: {exc}") from None


def refusing(command: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """`command`, printing a Refused file's message and exiting 2."""

    @functools.wraps(command)
    def run(args: argparse.Namespace) -> int:
        try:
            return command(args)
        except Refused as exc:
            print(f"refused: {exc}", file=sys.stderr)
            return 2

    return run


@refusing
def cmd_validate(args: argparse.Namespace) -> int:
    building = _load(args.file)
    if building is None:
        return 1
    problems = validate(building, coverage_radius_m=args.radius)
    for problem in problems:
        print(f"{args.file}: {problem}")
    if problems:
        print(f"{len(problems)} problem(s)", file=sys.stderr)
        return 1
    floors = len(building.floors)
    landmarks = sum(len(f.landmarks) for f in building.floors)
    stations = sum(len(f.stations) for f in building.floors)
    print(f"{args.file}: ok ({floors} floors, {landmarks} landmarks, {stations} stations)")
    return 0


@refusing
def cmd_locate(args: argparse.Namespace) -> int:
    from robot_agent.localization import Localizer  # the agent's localization (3.2)

    building = _load(args.map)
    if building is None:
        return 1
    localizer = Localizer(BuildingIndex(building))
    result = localizer.update(args.line, floor_hint=args.floor, planned_next_landmark=args.next)
    if result.pose is None:
        print(f"no pose: {result.status}: {result.detail}", file=sys.stderr)
        return 1
    print(json.dumps(result.pose.model_dump()))
    return 0


def _survey_floor(
    number: int, rows: list[SheetRow], base: Floor | None
) -> tuple[Floor, SolvedFloor]:
    """The floor with the sheet's measurements and solved positions (`maps.survey`, the
    solver and origin rule of the API and the editor); the base floor's other landmarks stay."""
    orientations = {r.measurement.to_id: r.orientation for r in rows if r.orientation is not None}
    solved = survey_floor(
        base,
        [r.measurement for r in rows],
        orientations=orientations,
        rows=[r.row for r in rows],
    )
    floor = (
        base.model_copy(deep=True)
        if base is not None
        else Floor(number=number, name=f"floor {number}")
    )
    apply_survey(floor, solved)
    floor.origin_landmark = solved.origin_id
    return floor, solved


@refusing
def cmd_survey(args: argparse.Namespace) -> int:
    try:
        rows = _read_sheet(args.sheet)
    except SheetError as exc:
        for problem in exc.problems:
            print(f"{args.sheet}: {problem}", file=sys.stderr)
        return 1
    base = None
    if args.map:
        base = _load(args.map)
        if base is None:
            return 1
    by_floor: dict[int, list[SheetRow]] = defaultdict(list)
    for r in rows:
        by_floor[r.floor].append(r)
    base_floors = {f.number: f for f in base.floors} if base else {}
    floors: dict[int, Floor] = dict(base_floors)
    trouble = 0
    for number in sorted(by_floor):
        try:
            floor, solved = _survey_floor(number, by_floor[number], base_floors.get(number))
        except SurveyError as exc:
            print(f"floor {number}: {exc}", file=sys.stderr)
            return 1
        floors[number] = floor
        result = solved.result
        print(
            f"floor {number}: {len(result.positions)} landmarks from "
            f"{len(by_floor[number])} measurements, origin {solved.origin_id}, "
            f"noise sigma {result.sigma_m * 100:.2f} cm"
        )
        flags = {f.index: f for f in solved.flags()}
        marks = {
            "outlier": "  OUTLIER (left out)",
            "suspect": "  SUSPECT (as likely wrong: one loop, cannot tell which)",
            "residual": "  OVER THE LIMIT",
        }
        index = {id(m): k for k, m in enumerate(solved.measurements)}
        for m, residual in result.residuals:
            k = index[id(m)]
            flag = flags.get(k)
            print(
                f"  row {solved.rows[k]}: {m.from_id} -> {m.to_id} "
                f"residual {residual * 100:.2f} cm{marks[flag.kind] if flag else ''}"
            )
        for _, message in solved.unfit():
            print(f"  check: {message}")
        trouble += len(solved.unfit())
    name = base.name if base else pathlib.Path(args.sheet).stem
    elevators = base.elevators if base else []
    building = Building(name=name, floors=[floors[n] for n in sorted(floors)], elevators=elevators)
    save_building(building, args.out)
    print(f"wrote {args.out}")
    return 1 if trouble else 0


@refusing
def cmd_stats(args: argparse.Namespace) -> int:
    building = _load(args.file)
    if building is None:
        return 1
    print(format_path_counts(path_counts(building)))
    return 0


@refusing
def cmd_export(args: argparse.Namespace) -> int:
    building = _load(args.file)
    if building is None:
        return 1
    try:
        write_sheet(rows_from_building(building), args.out)
    except SheetError as exc:
        print(exc, file=sys.stderr)
        return 1
    print(f"wrote {args.out}")
    return 0


@refusing
def cmd_refine(args: argparse.Namespace) -> int:
    """Suggestions from robots' survey readings; exit 1 when there is any (0: none)."""
    from maps.refine import PairStats, format_suggestions, suggest

    building = _load(args.map)
    if building is None:
        return 1
    if (args.readings is None) == (args.server is None):
        print("give a readings file or --server URL (one of them)", file=sys.stderr)
        return 2
    source = args.readings or args.server
    try:
        text = (
            pathlib.Path(args.readings).read_text()
            if args.readings
            else _fetch_readings(args.server, args.version)
        )
        data = json.loads(text)
        stats = [PairStats.from_dict(row) for row in data["pairs"]]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"{source}: no survey readings ({exc})", file=sys.stderr)
        return 2
    found = suggest(
        BuildingIndex(building),
        stats,
        threshold_m=args.threshold,
        min_readings=args.min_readings,
        min_robots=args.min_robots,
    )
    version = data.get("map_version")
    readings = sum(s.n for s in stats)
    print(f"{len(stats)} pair statistics, {readings} readings (map version {version})")
    for line in format_suggestions(found, args.threshold):
        print(line)
    return 1 if found.moved or found.offsets else 0


def _fetch_readings(server: str, version: int | None) -> str:
    """GET /api/v1/map/survey/readings from `server` with the bearer `LABFLEET_TOKEN`."""
    url = server.rstrip("/") + "/api/v1/map/survey/readings"
    if version is not None:
        url += f"?version={version}"
    token = os.environ.get("LABFLEET_TOKEN", "")
    if not token:
        raise ValueError("set LABFLEET_TOKEN to a map editor's access token")
    request = urllib.request.Request(url, headers={"Authorization": f"Bearer {token}"})
    with urllib.request.urlopen(request, timeout=30) as answer:
        return answer.read().decode()


def cmd_schema(args: argparse.Namespace) -> int:
    write_building_json_schema(args.out)
    print(f"wrote {args.out}")
    return 0


def add_map_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register the `map` command group on a `labfleet` subparsers object."""
    group = subparsers.add_parser("map", help="building map files: validate, locate, survey, ...")
    commands = group.add_subparsers(dest="map_command", metavar="MAP_COMMAND", required=True)

    p = commands.add_parser("validate", help="check a map file; print each problem")
    p.add_argument("file")
    p.add_argument(
        "--radius",
        type=float,
        default=DEFAULT_COVERAGE_RADIUS_M,
        help="landmark coverage radius, metres (default %(default)s)",
    )
    p.set_defaults(func=cmd_validate)

    p = commands.add_parser("locate", help="pose from one raw StarGazer line (Algorithm 1)")
    p.add_argument("--map", required=True, help="building map file")
    p.add_argument("--floor", type=int, default=None, help="floor the elevator car is at")
    p.add_argument("--next", type=int, default=None, help="next landmark on the planned path")
    p.add_argument("line", help="raw serial line, e.g. '~^I2101|+0.00|+10.00|-5.00|240.00`'")
    p.set_defaults(func=cmd_locate)

    p = commands.add_parser("survey", help="landmark positions from a measurement sheet (eq. 2)")
    p.add_argument("sheet", help=".csv or .xlsx with floor, from, to, dx, dy, orientation")
    p.add_argument("--out", required=True, help="map file to write")
    p.add_argument("--map", default=None, help="base map whose floors get the new positions")
    p.set_defaults(func=cmd_survey)

    p = commands.add_parser(
        "refine",
        help="suggest offset corrections and moved landmarks from robots' readings",
        description="Compare the offsets robots read between landmarks while driving "
        "(GET /api/v1/map/survey/readings, saved as JSON) with the map: print each landmark "
        "that has moved and each offset that disagrees, with the evidence (n, mean, SD). "
        "Nothing is changed; exit 1 when there is a suggestion.",
    )
    p.add_argument("map", help="building map file (the version the readings were taken on)")
    p.add_argument("readings", nargs="?", help="JSON of GET /api/v1/map/survey/readings")
    p.add_argument(
        "--server",
        help="or read them from this server (http://host:8000), token in LABFLEET_TOKEN",
    )
    p.add_argument("--version", type=int, default=None, help="map version (default current)")
    p.add_argument("--threshold", type=float, default=0.05, help="metres (default %(default)s)")
    p.add_argument(
        "--min-readings", type=int, default=10, help="readings needed (default %(default)s)"
    )
    p.add_argument(
        "--min-robots", type=int, default=2, help="robots needed for a move (default %(default)s)"
    )
    p.set_defaults(func=cmd_refine)

    p = commands.add_parser("stats", help="paths to author: backbone method vs static (Table 1)")
    p.add_argument("file")
    p.set_defaults(func=cmd_stats)

    p = commands.add_parser("export", help="write the map's measurements as a sheet")
    p.add_argument("file")
    p.add_argument("--out", required=True, help=".csv or .xlsx")
    p.set_defaults(func=cmd_export)

    p = commands.add_parser("schema", help="write the JSON Schema of map files")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_schema)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="labfleet")
    add_map_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
