"""The default panel reading (`--layout auto`), without and with a panel profile (issue 18).

For each kind of frame, every floor button is asked for; a hit is a press point inside
the floor's button, wrong inside another button (or the LED display), a miss no answer
or a press on nothing. Rendered panels: both renderers, the tuning seeds and the held-out
seeds (never used to choose a threshold). Photographs: valid/ (never tuned on), overall
and by the side of the floor's button box (< 20, 20-40, > 40 px). ms per image covers the
look and every floor's answer.

    cd benchmarks && python vision_default.py [--photo-limit N] [--seeds N]
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from collections.abc import Iterable

from vision_cases import HELD_OUT_SEEDS, TUNING_SEEDS, Case, photo_cases, rendered_cases

from robot_agent.vision.panel import PanelReader
from robot_agent.vision.panel_answer import answer, look
from robot_agent.vision.settings import VisionSettings

SIZES = (("< 20 px", 0.0, 20.0), ("20-40 px", 20.0, 40.0), ("> 40 px", 40.0, 1e9))


def measure(reader: PanelReader, cases: Iterable[Case], with_profile: bool) -> dict:
    """Outcomes per query (with the button's side) and seconds per frame."""
    outcomes: list[tuple[str, float]] = []
    seconds = 0.0
    frames = 0
    for case in cases:
        begin = time.perf_counter()
        seen = look(reader, case.image, case.profile if with_profile else None, case.mirrored)
        answers = {floor: answer(reader, seen, floor) for floor in case.floors}
        seconds += time.perf_counter() - begin
        frames += 1
        for floor, got in answers.items():
            point = got.match.center_px if got.found and got.match else None
            outcomes.append((case.judge(floor, point), case.sides[floor]))
    return {"outcomes": outcomes, "seconds": seconds, "frames": frames}


def row(name: str, outcomes: list[tuple[str, float]], ms: float | None) -> str:
    counts = Counter(o for o, _ in outcomes)
    n = max(len(outcomes), 1)
    timing = f"{ms:9.0f}" if ms is not None else f"{'':9}"
    return (
        f"  {name:34}{100 * counts['hit'] / n:7.1f}%{100 * counts['wrong'] / n:8.2f}%"
        f"{timing}   ({len(outcomes)} queries, {counts['hit']} hit, {counts['wrong']} wrong)"
    )


def report(title: str, result: dict, by_size: bool = False) -> None:
    ms = 1000 * result["seconds"] / max(result["frames"], 1)
    print(row(title, result["outcomes"], ms))
    if by_size:
        for name, low, high in SIZES:
            part = [(o, s) for o, s in result["outcomes"] if low <= s < high]
            print(row(f"  button {name}", part, None))


def main(photo_limit: int | None = None, seeds: int | None = None) -> None:
    # Unknown buildings: no floor aliases (an alias would turn "0" into "G").
    reader = PanelReader(VisionSettings(floor_aliases={}))
    reader.engine.warm_up()
    # Frames are made (or read) as they are measured: all at once they would not fit.
    # All held-out seeds; the first 100 tuning seeds of each renderer beside them.
    rendered = {
        f"{source} {kind}": (source, seed_range[: seeds or default])
        for kind, ranges, default in (
            ("held-out", HELD_OUT_SEEDS, None),
            ("tuning", TUNING_SEEDS, 100),
        )
        for source, seed_range in ranges.items()
    }
    print("default panel reading (layout auto): hit / wrong / ms per image")
    print("(photographs: Elevator Button Recognition v1, sun-moon-university, CC BY 4.0)")
    for mode, with_profile in (("no profile", False), ("with profile", True)):
        print(f"\n{mode}:{'hit':>31}{'wrong':>9}{'ms':>9}")
        for name, (source, seed_range) in rendered.items():
            cases = rendered_cases(source, seed_range)
            report(f"rendered {name}", measure(reader, cases, with_profile))
        photos = measure(reader, photo_cases("valid", 0, photo_limit), with_profile)
        report(f"photographs valid/ ({photos['frames']} images)", photos, by_size=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--photo-limit", type=int, default=None, help="first N valid/ images")
    parser.add_argument("--seeds", type=int, default=None, help="first N seeds of each range")
    args = parser.parse_args()
    main(args.photo_limit, args.seeds)
