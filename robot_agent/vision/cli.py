"""`labfleet vision ...`: find the entry button or a floor button in an image, print JSON."""

from __future__ import annotations

import argparse
import json
import re
import sys
from typing import Any

from pydantic import ValidationError

from robot_agent.vision.entry import detect_entry_button
from robot_agent.vision.geometry import locate
from robot_agent.vision.image_io import VisionInputError, load_depth, load_image
from robot_agent.vision.panel_profile import ProfileError, ReadingProfile, load_profile
from robot_agent.vision.settings import VisionSettings

EXIT_OK = 0
EXIT_BAD_INPUT = 2


def _not_found() -> dict[str, Any]:
    return {
        "found": False,
        "center_px": None,
        "bbox": None,
        "text": None,
        "score": None,
        "xyz_m": None,
    }


def _xyz_list(xyz: Any) -> list[float] | None:
    return None if xyz is None else [round(float(c), 4) for c in xyz]


def _settings() -> VisionSettings | None:
    """The vision settings from LABFLEET_VISION_* variables, or None after printing which
    variable is malformed and why."""
    try:
        return VisionSettings()
    except ValidationError as error:
        for problem in error.errors():
            field = "_".join(str(part) for part in problem["loc"]).upper()
            name = f"{VisionSettings.model_config['env_prefix']}{field}"
            print(f"error: {name}: {problem['msg']}", file=sys.stderr)
        return None


def run_entry_button(args: argparse.Namespace) -> int:
    """Detect the entry button (3.4.1) and print the JSON result; 2 on bad input."""
    settings = _settings()
    if settings is None:
        return EXIT_BAD_INPUT
    try:
        image = load_image(args.image, settings)
        depth = load_depth(args.depth, image.shape[:2], settings) if args.depth else None
    except VisionInputError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    detection = detect_entry_button(image, method=args.method, settings=settings)
    result = _not_found()
    if detection is not None:
        located = locate(*detection.center_px, depth, settings) if depth is not None else None
        result.update(
            found=True,
            center_px=[round(c, 1) for c in detection.center_px],
            bbox=list(detection.bbox),
            text="entry",
            score=round(detection.score, 3),
            xyz_m=_xyz_list(located[1]) if located else None,
        )
    print(json.dumps(result))
    return EXIT_OK


def _panel_profile(args: argparse.Namespace) -> ReadingProfile | None:
    """The profile `--profile FILE` or `--labels A,B,...` give (ProfileError if unusable)."""
    if args.profile and args.labels:
        raise ProfileError("give --profile or --labels, not both")
    if args.profile:
        return load_profile(args.profile)
    if args.labels is not None:
        return ReadingProfile.from_labels(args.labels)
    return None


def run_panel(args: argparse.Namespace) -> int:
    """Find the button of `--floor` on a cabin panel (3.4.2) and print JSON; 2 on bad input.

    `--layout auto` (the default) is the safe reading of `panel_answer.py`: it answers
    only when confident, else prints `found: false` with a `reason`. The other layouts run
    one pipeline as it is, for experts.
    """
    from robot_agent.vision.panel import PanelReader  # loads OCR only for this command
    from robot_agent.vision.panel_answer import check_frame, read_panel

    settings = _settings()
    if settings is None:
        return EXIT_BAD_INPUT
    if not args.floor.strip():
        print("error: --floor must not be empty", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        profile = _panel_profile(args)
        if profile is not None:
            profile.label_for(args.floor)
    except ProfileError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        image = load_image(args.image, settings)
        depth = load_depth(args.depth, image.shape[:2], settings) if args.depth else None
    except VisionInputError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    reader = PanelReader(settings)
    result = _not_found() | {"reason": None}
    if args.layout == "auto":
        answer = read_panel(reader, image, args.floor, profile, args.mirrored, depth)
        match, result["reason"] = answer.match, (answer.reason or None)
    else:
        match = None
        problem = check_frame(image)
        if problem is None:
            match = reader.find_floor_button(
                image, args.floor, mirrored=args.mirrored, layout=args.layout, depth=depth
            )
        result["reason"] = problem or (None if match else f"layout {args.layout}: no match")
    if match is not None:
        result.update(
            found=True,
            center_px=[round(c, 1) for c in match.center_px],
            bbox=list(match.bbox),
            text=match.text,
            score=round(match.score, 3),
            xyz_m=_xyz_list(match.xyz_arm_m),
        )
    print(json.dumps(result))
    return EXIT_OK


class _LabelParser(argparse.ArgumentParser):
    """A parser that takes floor labels under the ground as values: `--floor -1`,
    `--labels -1,0,1,2` (argparse would read "-1,0,1,2" as an unknown option)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\d[\w,.\-]*$")


def add_vision_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register `vision entry-button` and `vision panel`; each parser sets `func`.

    Both print `{"found", "center_px", "bbox", "text", "score", "xyz_m"}` (xyz in the arm
    frame, metres, when a depth frame is given; `panel` adds `reason`, why nothing was
    found) and exit 0 when they ran, 2 for a bad file or profile.
    """
    vision = subparsers.add_parser("vision", help="elevator button vision (paper 3.4.1-3.4.2)")
    commands = vision.add_subparsers(
        dest="vision_command", required=True, parser_class=_LabelParser
    )

    entry = commands.add_parser("entry-button", help="find the entry button's landmark")
    entry.add_argument("image", help="camera frame (PNG/JPEG)")
    entry.add_argument("--depth", help="depth frame (.npy, metres or uint16 mm)")
    entry.add_argument(
        "--method", choices=("hsl", "rgb"), default="hsl", help="colour model (default hsl)"
    )
    entry.set_defaults(func=run_entry_button)

    panel = commands.add_parser("panel", help="find a floor's button on the cabin panel")
    panel.add_argument("image", help="camera frame (PNG/JPEG)")
    panel.add_argument("--floor", required=True, help="floor label, e.g. 2, B1, G")
    panel.add_argument("--depth", help="depth frame (.npy, metres or uint16 mm)")
    panel.add_argument(
        "--mirrored", action="store_true", help="the frame is mirrored (Kinect stream)"
    )
    panel.add_argument(
        "--profile",
        help="the elevator's panel profile (YAML/JSON: labels per floor, label_side, ...)",
    )
    panel.add_argument(
        "--labels", help="the panel's labels as they appear, comma-separated, e.g. -1,0,1,2"
    )
    panel.add_argument(
        "--layout",
        choices=("auto", "left", "right", "on", "faces"),
        default="auto",
        help="auto (default, what a robot uses): every pipeline, an answer only when"
        " confident; experts: left/right/on the button, faces (photographs), one pipeline",
    )
    panel.set_defaults(func=run_panel)


def main(argv: list[str] | None = None) -> int:
    """Run `vision ...` standalone: `python -m robot_agent.vision.cli panel IMG --floor 2`."""
    parser = argparse.ArgumentParser(prog="labfleet")
    add_vision_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["vision", *(argv if argv is not None else sys.argv[1:])])
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
