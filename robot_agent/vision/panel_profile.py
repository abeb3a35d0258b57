"""What the robot knows about a cabin panel before it looks: the elevator's panel profile.

The map's `maps.model.PanelProfile` (labels per floor as they appear, label side, button
shape, reference photo) as the reader uses it, or a bare label list (`--labels -1,0,1,2`).
The label of a floor comes from here, never from a guess (issue 18).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import ValidationError

from maps.model import Elevator, PanelProfile
from robot_agent.vision.labels import normalise_label

LabelSide = Literal["left", "right", "on"]


class ProfileError(ValueError):
    """A panel profile that cannot be used; the message says why."""


@dataclass(frozen=True)
class ReadingProfile:
    """The labels a panel shows (as written on it) and where they sit.

    `floors` maps floor numbers to labels where the profile came from a map; `label_side`
    is as a person facing the panel sees it (None: not known).
    """

    labels: tuple[str, ...]
    label_side: LabelSide | None = None
    button_shape: str | None = None
    floors: Mapping[int, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.labels:
            raise ProfileError("a panel profile needs at least one label")
        normalised = [normalise_label(label) for label in self.labels]
        empty = [label for label, norm in zip(self.labels, normalised, strict=True) if not norm]
        if empty:
            raise ProfileError(f"panel label {empty[0]!r} has no letter or digit")
        twice = sorted({n for n in normalised if normalised.count(n) > 1})
        if twice:
            raise ProfileError(f"panel label {twice[0]!r} appears more than once")

    @classmethod
    def from_map(cls, panel: PanelProfile) -> ReadingProfile:
        """The reading profile of a map elevator's `panel`."""
        ordered = dict(sorted(panel.labels.items()))
        return cls(tuple(ordered.values()), panel.label_side, panel.button_shape, ordered)

    @classmethod
    def from_labels(cls, text: str, label_side: LabelSide | None = None) -> ReadingProfile:
        """A profile of comma-separated labels, e.g. "-1,0,1,2" or "UG,EG,1.OG"."""
        labels = tuple(part.strip() for part in text.split(",") if part.strip())
        return cls(labels, label_side)

    def label_for(self, wanted: str) -> str:
        """The profile's label for `wanted`: a label of the profile (compared normalised),
        or a floor number of a map profile ("0" -> "EG"); ProfileError otherwise."""
        key = normalise_label(wanted)
        for label in self.labels:
            if normalise_label(label) == key:
                return label
        try:
            number = int(wanted.strip())
        except ValueError:
            number = None
        if number is not None and number in self.floors:
            return self.floors[number]
        raise ProfileError(
            f"floor {wanted!r} is not on this panel (its labels: {', '.join(self.labels)})"
        )


def load_profile(path: str | Path) -> ReadingProfile:
    """A profile file (YAML or JSON): a map's `panel` object, or an elevator holding one;
    ProfileError naming the file and what is wrong."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ProfileError(f"{path}: cannot read the profile ({error})") from None
    try:
        data: Any = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as error:
        raise ProfileError(f"{path}: not YAML/JSON ({str(error).splitlines()[0]})") from None
    if isinstance(data, dict) and isinstance(data.get("panel"), dict):
        data = data["panel"]
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: a profile is a mapping with 'labels' (floor -> label)")
    try:
        panel = PanelProfile.model_validate(data)
    except ValidationError as error:
        problem = error.errors()[0]
        where = ".".join(str(p) for p in problem["loc"]) or "profile"
        raise ProfileError(f"{path}: {where}: {problem['msg']}") from None
    return ReadingProfile.from_map(panel)


def elevator_profile(elevator: Elevator) -> ReadingProfile | None:
    """The reading profile of a map elevator's panel (None: it has none)."""
    return None if elevator.panel is None else ReadingProfile.from_map(elevator.panel)
