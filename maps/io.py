"""Building map files: YAML in, YAML out, with errors that name the file, line and field."""

from __future__ import annotations

import pathlib
from typing import Any

import yaml
from pydantic import ValidationError

from maps.model import Building

BUILDINGS_DIR = pathlib.Path(__file__).parent / "buildings"


class MapFileError(ValueError):
    """A map file that cannot be read as a building; `problems` has one line per error."""

    def __init__(self, path: str, problems: list[str]) -> None:
        self.path = path
        self.problems = problems
        super().__init__(f"{path}: " + "; ".join(problems))


def default_building_path() -> pathlib.Path:
    """The shipped sample building modelled on the paper's CELISCA lab."""
    return BUILDINGS_DIR / "celisca.yaml"


def building_from_dict(data: Any) -> Building:
    """A Building from plain data (parsed YAML or JSON); raises pydantic's ValidationError."""
    return Building.model_validate(data)


def _field_name(loc: tuple[int | str, ...]) -> str:
    """`floors[0].landmarks[3].id` from a pydantic error location."""
    text = ""
    for part in loc:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += ("." if text else "") + str(part)
    return text or "(document)"


def _line_of(root: yaml.Node | None, loc: tuple[int | str, ...]) -> int | None:
    """1-based line of the YAML node at `loc`, or of its deepest existing parent."""
    node = root
    line = None if node is None else node.start_mark.line + 1
    for part in loc:
        child = None
        if isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                if str(key.value) == str(part):
                    child = value
                    break
        elif (
            isinstance(node, yaml.SequenceNode)
            and isinstance(part, int)
            and 0 <= part < len(node.value)
        ):
            child = node.value[part]
        if child is None:
            break
        node = child
        line = node.start_mark.line + 1
    return line


def load_building(path: str | pathlib.Path) -> Building:
    """Read a building YAML file.

    Raises MapFileError whose problems each name the file, the line (when known) and the
    field, e.g. ``celisca.yaml:41: floors[0].landmarks[3].id: Input should be ...``.
    """
    path = pathlib.Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise MapFileError(str(path), [f"cannot read: {exc.strerror or exc}"]) from None
    try:
        root = yaml.compose(text)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        problem = getattr(exc, "problem", None) or str(exc)
        raise MapFileError(str(path), [f"{where}: not valid YAML: {problem}"]) from None
    try:
        return building_from_dict(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors(include_url=False):
            loc = tuple(err["loc"])
            line = _line_of(root, loc)
            where = f"{path}:{line}" if line is not None else str(path)
            problems.append(f"{where}: {_field_name(loc)}: {err['msg']}")
        raise MapFileError(str(path), problems) from None


class _FlowMap(dict):
    """A mapping written on one line: `{id: 2101, x: 0.0, y: 0.0, orientation: 90.0}`."""


class _MapDumper(yaml.SafeDumper):
    pass


_MapDumper.add_representer(
    _FlowMap, lambda d, m: d.represent_mapping("tag:yaml.org,2002:map", m, flow_style=True)
)


def _is_flat(value: Any) -> bool:
    scalar = (str, int, float, bool, type(None))
    return isinstance(value, scalar) or (
        isinstance(value, list) and all(isinstance(v, scalar) for v in value)
    )


def _flow_leaves(data: Any) -> Any:
    """List items that are flat mappings (landmarks, nodes, paths, ...) become one line each."""
    if isinstance(data, dict):
        return {k: _flow_leaves(v) for k, v in data.items()}
    if isinstance(data, list):
        return [
            _FlowMap(v)
            if isinstance(v, dict) and all(map(_is_flat, v.values()))
            else _flow_leaves(v)
            for v in data
        ]
    return data


def dump_building_yaml(building: Building) -> str:
    """The building as YAML in model field order; `load_building` reads it back equal."""
    data = _flow_leaves(building.model_dump())
    return yaml.dump(data, Dumper=_MapDumper, sort_keys=False, allow_unicode=True, width=120)


def save_building(building: Building, path: str | pathlib.Path) -> None:
    """Write the building as YAML to `path` (replacing the file atomically)."""
    path = pathlib.Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(dump_building_yaml(building), encoding="utf-8")
    tmp.replace(path)
