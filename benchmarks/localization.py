"""Localization throughput: raw StarGazer lines -> building-frame poses (Algorithm 1, eqs. 5-7).

Prints readings per second in one process for maps of 10 and 10,000 landmarks; the lookup is
a dict, so the two should be about equal.
"""

from __future__ import annotations

import argparse
import random
import time

from maps.generate import landmark_field
from maps.index import BuildingIndex
from robot_agent.localization import Localizer, reading_for_pose
from robot_agent.stargazer import format_line


def _setup(landmarks: int, readings: int, floors: int, seed: int = 1):
    """A localizer on a map of `landmarks` landmarks, and readings and lines under them."""
    index = BuildingIndex(landmark_field(landmarks, floors=floors))
    rng = random.Random(seed)
    placed = list(index.landmarks.values())
    sample = [
        reading_for_pose(
            p, p.x + rng.uniform(-1, 1), p.y + rng.uniform(-1, 1), rng.uniform(-180, 180)
        )
        for p in (rng.choice(placed) for _ in range(readings))
    ]
    return Localizer(index), sample, [format_line([r]) for r in sample]


def _round(localizer: Localizer, sample: list, lines: list[str]) -> tuple[float, float]:
    """(located readings/s, parsed-and-updated lines/s) for one pass."""
    start = time.perf_counter()
    for reading in sample:
        localizer.locate(reading)
    located = len(sample) / (time.perf_counter() - start)
    start = time.perf_counter()
    for line in lines:
        localizer.update(line)
    return located, len(lines) / (time.perf_counter() - start)


def main(readings: int = 200_000, rounds: int = 5) -> None:
    """Print one line per map size: best of `rounds` interleaved passes (less load noise)."""
    setups = {n: _setup(n, readings, floors) for n, floors in ((10, 2), (10_000, 20))}
    best = {n: (0.0, 0.0) for n in setups}
    for _ in range(rounds):
        for n, setup in setups.items():
            located, updated = _round(*setup)
            best[n] = (max(best[n][0], located), max(best[n][1], updated))
    for n, (located, updated) in best.items():
        print(
            f"localization {n:>6} landmarks: {located:>10,.0f} readings/s (locate), "
            f"{updated:>9,.0f} lines/s (parse + update)"
        )
    print(f"ratio 10 / 10,000 landmarks: {best[10][0] / best[10_000][0]:.2f} (aim ~1)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--readings", type=int, default=200_000)
    main(parser.parse_args().readings)
