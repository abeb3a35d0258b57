"""Building map files: YAML in, YAML out, with errors that name the file, line and field.

Reading refuses YAML aliases and caps size, depth and node count (`maps.limits`).
"""

from __future__ import annotations

import pathlib
from typing import Any

import yaml
from pydantic import ValidationError

from maps.limits import MB, FileRefused, Limits
from maps.model import Building

BUILDINGS_DIR = pathlib.Path(__file__).parent / "buildings"


class MapFileError(ValueError):
    """A map file that cannot be read as a building; `problems` has one line per error."""

    def __init__(self, path: str, problems: list[str]) -> None:
        self.path = path
        self.problems = problems
        super().__init__(f"{path}: " + "; ".join(problems))

    def __reduce__(self) -> tuple[type, tuple[str, list[str]]]:
        return type(self), (self.path, self.problems)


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


# libyaml when it is there (10x faster); the checks below work with either loader.
_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _check_events(text: str, limits: Limits) -> None:
    """Refuse aliases, deep nesting and too many nodes before any node is built.

    Aliases are what YAML bombs are made of: a few KB that expand into millions of
    elements. A map file never needs them, so they are refused outright.
    """
    depth = nodes = 0
    for event in yaml.parse(text, Loader=_Loader):
        if isinstance(event, yaml.AliasEvent):
            raise FileRefused(
                f"YAML aliases are not allowed (*{event.anchor}); write each element out",
                line=event.start_mark.line + 1,
            )
        if isinstance(event, yaml.ScalarEvent | yaml.CollectionStartEvent):
            nodes += 1
            if nodes > limits.max_yaml_nodes:
                raise FileRefused(
                    f"more than {limits.max_yaml_nodes} YAML nodes; split the building",
                    line=event.start_mark.line + 1,
                )
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > limits.max_yaml_depth:
                raise FileRefused(
                    f"YAML nested deeper than {limits.max_yaml_depth} levels",
                    line=event.start_mark.line + 1,
                )
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def parse_yaml(text: str, limits: Limits = Limits()) -> tuple[yaml.Node | None, Any]:
    """The node tree (for line numbers) and the data of one YAML document.

    Raises FileRefused for a file over the caps of `limits` (size, aliases, depth, nodes) and
    yaml.YAMLError for one that is not YAML.
    """
    if len(text) > limits.max_file_bytes:
        raise FileRefused(f"the file is larger than {limits.max_file_bytes // MB} MB")
    _check_events(text, limits)
    loader = _Loader(text)
    try:
        root = loader.get_single_node()
        try:
            data = loader.construct_document(root) if root is not None else None
        except ValueError as exc:  # e.g. an integer of more than 4300 digits
            mark = getattr(root, "start_mark", None)
            raise yaml.constructor.ConstructorError(problem=str(exc), problem_mark=mark) from None
    finally:
        loader.dispose()
    return root, data


def _yaml_problem(path: str, exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None)
    where = f"{path}:{mark.line + 1}" if mark is not None else path
    problem = getattr(exc, "problem", None) or str(exc)
    return f"{where}: not valid YAML: {problem}"


def parse_building(text: str, path: str, limits: Limits = Limits()) -> Building:
    """A building from the text of a map file named `path` (for the messages).

    Raises MapFileError whose problems each name the file, the line (when known) and the
    field, e.g. ``celisca.yaml:41: floors[0].landmarks[3].id: Input should be ...``, or
    FileRefused for a file over the caps of `limits`.
    """
    try:
        root, data = parse_yaml(text, limits)
    except yaml.YAMLError as exc:
        raise MapFileError(path, [_yaml_problem(path, exc)]) from None
    try:
        return building_from_dict(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors(include_url=False):
            loc = tuple(err["loc"])
            line = _line_of(root, loc)
            where = f"{path}:{line}" if line is not None else path
            problems.append(f"{where}: {_field_name(loc)}: {err['msg']}")
        raise MapFileError(path, problems) from None


def read_text(path: str | pathlib.Path, limits: Limits = Limits()) -> str:
    """The UTF-8 text of a file of at most `limits.max_file_bytes`; raises MapFileError."""
    path = pathlib.Path(path)
    try:
        with path.open("rb") as handle:
            content = handle.read(limits.max_file_bytes + 1)
    except OSError as exc:
        raise MapFileError(str(path), [f"cannot read: {exc.strerror or exc}"]) from None
    if len(content) > limits.max_file_bytes:
        raise FileRefused(f"the file is larger than {limits.max_file_bytes // MB} MB")
    try:
        return content.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MapFileError(str(path), [f"{path}: not UTF-8 text (byte {exc.start})"]) from None


def load_building(path: str | pathlib.Path, limits: Limits = Limits()) -> Building:
    """Read a building YAML file (in this process; `maps.safe_load` adds a worker).

    Raises MapFileError (see `parse_building`) or FileRefused.
    """
    return parse_building(read_text(path, limits), str(path), limits)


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
