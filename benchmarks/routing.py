"""Route query time on a generated building of 20 floors and 1,000 stations (3.3.2)."""

from __future__ import annotations

import argparse
import random
import time

from maps.generate import synthetic_building
from maps.routing import Router


def main(queries: int = 20_000, floors: int = 20, stations: int = 1000) -> None:
    """Print the router build time and route query p50 / p99 / max."""
    building = synthetic_building(floors=floors, stations_per_floor=stations // floors)
    start = time.perf_counter()
    router = Router(building)
    build_s = time.perf_counter() - start
    rng = random.Random(5)
    ids = list(router.index.stations)
    pairs = [tuple(rng.sample(ids, 2)) for _ in range(queries)]
    times = []
    for a, b in pairs:
        t0 = time.perf_counter()
        router.station_route(a, b)
        times.append(time.perf_counter() - t0)
    times.sort()
    p50, p99 = times[len(times) // 2], times[int(len(times) * 0.99)]
    print(
        f"routing {floors} floors x {stations // floors} stations ({len(ids)} stations, "
        f"{len(building.elevators)} elevators): build {build_s * 1000:.0f} ms; "
        f"query p50 {p50 * 1e6:.0f} us, p99 {p99 * 1e6:.0f} us, max {times[-1] * 1e6:.0f} us "
        f"(aim p99 < 1000 us) over {queries} queries"
    )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=20_000)
    main(parser.parse_args().queries)
