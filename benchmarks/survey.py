"""Survey solve time: 5,000 noisy measurements with loops on one floor (eq. 2, least squares)."""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from maps.model import Measurement
from maps.survey import solve_survey


def _grid_measurements(count: int, noise_m: float, seed: int = 3):
    """A square grid of landmarks 2 m apart with about `count` neighbour measurements."""
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(count / 2)) + 1
    truth = {1 + i * side + j: (2.0 * i, 2.0 * j) for i in range(side) for j in range(side)}
    measurements = []
    for i in range(side):
        for j in range(side):
            a = 1 + i * side + j
            for b in ([a + side] if i + 1 < side else []) + ([a + 1] if j + 1 < side else []):
                if len(measurements) == count:
                    break
                measurements.append(
                    Measurement(
                        from_id=a,
                        to_id=b,
                        dx=truth[b][0] - truth[a][0] + rng.normal(0, noise_m),
                        dy=truth[b][1] - truth[a][1] + rng.normal(0, noise_m),
                    )
                )
    return truth, measurements


def main(count: int = 5000, repeats: int = 5) -> None:
    """Print the best and median solve time and the error against the truth."""
    truth, measurements = _grid_measurements(count, noise_m=0.01)
    bad = len(measurements) // 2
    measurements[bad] = measurements[bad].model_copy(update={"dx": measurements[bad].dx + 0.3})
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = solve_survey({}, measurements, 1)
        times.append(time.perf_counter() - start)
    worst = max(math.dist(result.positions[k], truth[k]) for k in result.positions)
    named = result.outliers == [measurements[bad]]
    print(
        f"survey {len(measurements)} measurements, {len(result.positions)} landmarks: "
        f"median {sorted(times)[len(times) // 2] * 1000:.0f} ms, best {min(times) * 1000:.0f} ms "
        f"(aim < 1000 ms); max position error {worst * 100:.1f} cm; "
        f"injected 0.3 m error named: {named}"
    )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--measurements", type=int, default=5000)
    main(parser.parse_args().measurements)
