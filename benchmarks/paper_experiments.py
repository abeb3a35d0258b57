"""The paper's experiments (section 4) repeated in the simulator, printed in its format.

- 50 single-floor jobs charger -> grasp -> place -> charger: success rate, and accuracy,
  mean and SD of the reached grasp, place and charger points (Tables 2 and 4);
- 10 multifloor jobs (floor 2 -> 3 and back): success rate, and the elevator entry point;
- jobs per hour for 5 robots sharing one elevator;
- a scatter of the reached positions like Figure 14, written to docs/performance/.

Reached positions are the simulator's ground truth (`TRUTH`) sampled while a robot stands
still within 15 cm of a point of interest: the robot's own belief is not what is measured.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import statistics
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

from labfleet_cli.stack import Stack
from maps.index import BuildingIndex
from maps.io import default_building_path, load_building
from robot_agent.rmc import RmcClient

SINGLE = ("st_sample_prep", "st_sealer")  # the paper's position 1 (grasp) and 2 (place)
MULTI = [("st_sample_prep", "st_plate_reader"), ("st_lc_ms", "st_centrifuge")]
FIGURE = Path(__file__).resolve().parents[1] / "docs" / "performance" / "figure14.png"


class Recorder:
    """Polls each robot's true pose and keeps one still pose per visit to a point."""

    def __init__(self, stack: Stack, points: dict[str, tuple[int, float, float]]) -> None:
        self.stack = stack
        self.points = points
        self.reached: dict[str, list[tuple[float, float]]] = defaultdict(list)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)

    def __enter__(self) -> Recorder:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(10)

    async def _run(self) -> None:
        await asyncio.gather(*(self._watch(r.port) for r in self.stack.sim_robots.values()))

    async def _watch(self, port: int) -> None:
        rmc = RmcClient()
        await rmc.connect("127.0.0.1", port)
        last: tuple[float, float] | None = None
        still_since = 0.0
        visiting: str | None = None
        while not self._stop.is_set():
            truth = await rmc.truth()
            now = await rmc.clock()
            here = (truth.x, truth.y)
            if last is None or math.dist(here, last) > 0.002:
                still_since, last = now, here
            near = self._near(truth.floor, here)
            if near is None:
                visiting = None
            elif near != visiting and now - still_since > 0.5:
                self.reached[near].append(here)
                visiting = near
            await asyncio.sleep(0.005)
        await rmc.close()

    def _near(self, floor: int, here: tuple[float, float]) -> str | None:
        for name, (f, x, y) in self.points.items():
            if f == floor and math.dist(here, (x, y)) < 0.15:
                return name
        return None


def run_jobs(stack: Stack, jobs: list[tuple[str, str]], timeout: float) -> tuple[int, int, float]:
    """Submit all jobs, wait for them; (completed, total, world seconds taken)."""
    t0 = world_clock(stack)
    ids = [stack.api("POST", "/jobs", {"source": s, "destination": d})["id"] for s, d in jobs]
    deadline = time.monotonic() + timeout
    statuses: dict[int, str] = {}
    while time.monotonic() < deadline and len(statuses) < len(ids):
        for job_id in ids:
            if job_id not in statuses:
                job = stack.api("GET", f"/jobs/{job_id}")
                if job["status"] in ("completed", "failed", "cancelled"):
                    statuses[job_id] = job["status"]
                    if job["status"] != "completed":
                        print(
                            f"  job {job_id} {job['status']}: {job['reason']} "
                            f"({job['events'][-1]['detail'][:120]})"
                        )
        time.sleep(0.5)
    for job_id in set(ids) - set(statuses):
        print(f"  job {job_id} did not end within {timeout:.0f} s")
    return sum(s == "completed" for s in statuses.values()), len(ids), world_clock(stack) - t0


def world_clock(stack: Stack) -> float:
    async def ask() -> float:
        rmc = RmcClient()
        await rmc.connect("127.0.0.1", next(iter(stack.sim_robots.values())).port)
        try:
            return await rmc.clock()
        finally:
            await rmc.close()

    return asyncio.run(ask())


def fleet(folder: Path, robots: list[str], speed: float) -> Stack:
    stack = Stack(folder)
    stack.env["LABFLEET_LIVE_VIEW_ENABLED"] = "false"
    stack.start_fleet(robots, speed=speed, batteries=[100.0] * len(robots))
    stack.wait_for(
        lambda: all(
            r["connected"] and r["status"] in ("idle", "charging") and r["map_version"]
            for r in stack.api("GET", "/robots")
        ),
        timeout=60,
    )
    return stack


def table(title: str, reached: dict[str, list[tuple[float, float]]], targets: dict) -> None:
    print(f"\n{title}: accuracy, mean and standard deviation in metres (cf. paper Tables 2, 4)")
    print(f"{'point':<22}{'axis':<6}{'accuracy':>10}{'mean':>12}{'SD':>12}{'n':>5}")
    for name, poses in reached.items():
        _, tx, ty = targets[name]
        for axis, values, target in (
            ("X", [p[0] for p in poses], tx),
            ("Y", [p[1] for p in poses], ty),
        ):
            mean = statistics.fmean(values)
            sd = statistics.stdev(values) if len(values) > 1 else 0.0
            print(
                f"{name:<22}{axis:<6}{mean - target:>10.4f}{mean:>12.4f}{sd:>12.6f}{len(values):>5}"
            )


def scatter(reached: dict[str, list[tuple[float, float]]], targets: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(reached)
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 4.6), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        _, tx, ty = targets[name]
        xs = [(p[0] - tx) * 100 for p in reached[name]]
        ys = [(p[1] - ty) * 100 for p in reached[name]]
        ax.scatter(xs, ys, s=12)
        ax.axhline(0, color="grey", lw=0.5)
        ax.axvline(0, color="grey", lw=0.5)
        ax.set_xlim(-8, 8)
        ax.set_ylim(-8, 8)
        ax.set_aspect("equal")
        ax.set_title(f"{name} (n={len(xs)})")
        ax.set_xlabel("x error (cm)")
        ax.set_ylabel("y error (cm)")
    fig.suptitle("Reached positions around the target points (cf. paper Figure 14)")
    fig.tight_layout()
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=90)
    print(f"\nscatter written to {FIGURE.relative_to(FIGURE.parents[2])}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--single", type=int, default=50)
    parser.add_argument("--multi", type=int, default=10)
    parser.add_argument("--throughput-jobs", type=int, default=15)
    parser.add_argument("--speed", type=float, default=40)
    args = parser.parse_args()

    index = BuildingIndex(load_building(default_building_path()))

    def point(station: str) -> tuple[int, float, float]:
        node = index.station_node(station)
        assert node is not None
        return node.floor, node.x, node.y

    entry = index.node(2, index.elevators["E1"].entries[2])
    assert entry is not None
    targets = {
        "grasping point": point(SINGLE[0]),
        "placing point": point(SINGLE[1]),
        "charging point": point("ch_2a"),
        "elevator entry point": (2, entry.x, entry.y),
    }
    with tempfile.TemporaryDirectory() as tmp:
        with (
            fleet(Path(tmp) / "single", ["1A"], args.speed) as stack,
            Recorder(stack, targets) as rec,
        ):
            ok, n, _ = run_jobs(stack, [SINGLE] * args.single, timeout=60 * args.single)
            single = dict(rec.reached)
        print(
            f"single-floor jobs (charger -> grasp -> place -> charger): {ok}/{n} succeeded "
            f"({100 * ok / n:.0f} %; paper: 100 %)"
        )

        with (
            fleet(Path(tmp) / "multi", ["1A"], args.speed) as stack,
            Recorder(stack, targets) as rec,
        ):
            jobs = [MULTI[k % 2] for k in range(args.multi)]
            ok_m, n_m, _ = run_jobs(stack, jobs, timeout=120 * args.multi)
            entries = rec.reached.get("elevator entry point", [])
        print(
            f"multifloor jobs (floors 2 <-> 3 by elevator): {ok_m}/{n_m} succeeded "
            f"({100 * ok_m / n_m:.0f} %; paper: 100 % of 10)"
        )

        robots = ["1A", "2B", "3C", "4D", "5E"]
        with fleet(Path(tmp) / "throughput", robots, args.speed) as stack:
            jobs = [MULTI[k % 2] for k in range(args.throughput_jobs)]
            ok_t, n_t, world_s = run_jobs(stack, jobs, timeout=120 * args.throughput_jobs)
        print(
            f"throughput, 5 robots sharing one elevator: {ok_t}/{n_t} multifloor jobs in "
            f"{world_s / 60:.1f} simulated minutes = {3600 * ok_t / world_s:.1f} jobs per hour"
        )

    reached = {k: v for k, v in single.items() if k != "elevator entry point" and v}
    if entries:
        reached["elevator entry point"] = entries
    table("reached positions", reached, targets)
    scatter(reached, targets)


if __name__ == "__main__":
    main()
