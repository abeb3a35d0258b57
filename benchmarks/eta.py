"""ETA error: predicted minus actual delivery, at submission and at pick-up, in the simulator.

Runs the real system as `labfleet demo` does (`labfleet_cli.stack.Stack`: the server, the
simulator and one agent per robot as processes, SQLite) with several robots sharing one
elevator, one of them low on charge (its jobs stop to charge), and submits a mixed workload
of single-floor and floor 2 <-> 3 jobs in bursts, so that jobs queue behind each other.

Every job's ETA is read from the REST job as a LIMS would: **at submission** the
`eta_delivery` of the POST answer (or of the first GET that has one), **at pick-up** the
`eta_delivery` of the first GET that shows `picked_up_at`. The error is that estimate
minus `delivered_at`; relative errors are over the job's duration (`delivered_at` minus
`created_at`), and at pick-up also over what was left (`delivered_at` minus
`picked_up_at`). The server learns its phase durations as it goes, so the first
`--warmup` jobs (the cold start of a fresh server) are reported apart.

The simulator runs `--speed` times faster than real time; the server sees real seconds.
`LABFLEET_ETA_MIN_CHANGE_S` is set to 30 world seconds (30 / speed real seconds) so that
ETAs are republished as often, in world time, as a real fleet's; errors are printed in
world seconds.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from labfleet_cli.stack import Stack

SINGLE = [
    ("st_sample_prep", "st_sealer"),
    ("st_incubator", "st_storage"),
    ("st_plate_reader", "st_pcr"),  # floor 3
    ("st_liquid_handler", "st_centrifuge"),
]
MULTI = [
    ("st_sample_prep", "st_plate_reader"),
    ("st_lc_ms", "st_centrifuge"),
    ("st_incubator", "st_pcr"),
    ("st_archive", "st_storage"),
]


@dataclass
class Tracked:
    id: int
    multifloor: bool
    created: datetime
    at_submission: datetime | None = None
    pickup_at_submission: datetime | None = None
    picked_up: datetime | None = None
    at_pickup: datetime | None = None
    delivered: datetime | None = None
    status: str = "queued"


def when(text: str | None) -> datetime | None:
    return datetime.fromisoformat(text) if text else None


def workload(count: int) -> list[tuple[str, str, bool]]:
    """Single-floor and multifloor jobs taking turns."""
    jobs = []
    for k in range(count):
        pool = MULTI if k % 2 else SINGLE
        source, destination = pool[(k // 2) % len(pool)]
        jobs.append((source, destination, pool is MULTI))
    return jobs


def poll(stack: Stack, tracked: dict[int, Tracked]) -> None:
    """Read every open job once; keep the first estimate, the pick-up one, the delivery."""
    for job in tracked.values():
        if job.status in ("completed", "failed", "cancelled"):
            continue
        answer = stack.api("GET", f"/jobs/{job.id}")
        job.status = answer["status"]
        if job.at_submission is None:
            job.at_submission = when(answer["eta_delivery"])
            job.pickup_at_submission = when(answer["eta_pickup"])
        if answer["picked_up_at"] and job.picked_up is None:
            job.picked_up = when(answer["picked_up_at"])
            job.at_pickup = when(answer["eta_delivery"])
        if answer["delivered_at"]:
            job.delivered = when(answer["delivered_at"])


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    k = min(len(ordered) - 1, max(0, round(q * (len(ordered) - 1))))
    return ordered[k]


def report(title: str, jobs: list[Tracked], speed: float) -> None:
    done = [j for j in jobs if j.delivered and j.at_submission and j.at_pickup and j.picked_up]
    print(f"\n{title}: {len(done)} delivered jobs with both estimates")
    if not done:
        return
    rows = []
    for label, pick in (
        ("at submission", lambda j: (j.at_submission, j.created)),
        ("at pick-up", lambda j: (j.at_pickup, j.created)),
        ("at pick-up, of what was left", lambda j: (j.at_pickup, j.picked_up)),
    ):
        errors, relative = [], []
        for j in done:
            predicted, since = pick(j)
            error = (predicted - j.delivered).total_seconds()
            errors.append(error * speed)
            relative.append(abs(error) / max(1e-6, (j.delivered - since).total_seconds()))
        rows.append((label, errors, relative))
    durations = [(j.delivered - j.created).total_seconds() * speed for j in done]
    print(
        f"job duration (submission to delivery), world s: median {statistics.median(durations):.0f}"
        f", min {min(durations):.0f}, max {max(durations):.0f}"
    )
    print(f"{'estimate':<30}{'p50 error':>11}{'p90 |error|':>13}{'p50 |rel|':>11}{'p90 |rel|':>11}")
    for label, errors, relative in rows:
        absolute = [abs(e) for e in errors]
        print(
            f"{label:<30}{statistics.median(errors):>+10.1f}s{percentile(absolute, 0.9):>12.1f}s"
            f"{statistics.median(relative):>10.1%}{percentile(relative, 0.9):>11.1%}"
        )
    for kind, multifloor in (("single-floor", False), ("multifloor", True)):
        part = [j for j in done if j.multifloor == multifloor]
        if part:
            rel = [
                abs((j.at_submission - j.delivered).total_seconds())
                / (j.delivered - j.created).total_seconds()
                for j in part
                if j.at_submission
            ]
            print(f"  {kind}: {len(part)} jobs, at submission p90 |rel| {percentile(rel, 0.9):.1%}")


def details(stack: Stack, jobs: list[Tracked], speed: float) -> None:
    """Each job: world seconds from submission, predicted at submission / actual."""
    print("\njob  kind   robot  charged  assigned  pick-up (pred/actual)  delivery (pred/actual)")
    for job in jobs:
        full = stack.api("GET", f"/jobs/{job.id}")
        assigned = next((when(e["ts"]) for e in full["events"] if e["kind"] == "assigned"), None)
        stopped = any(e["reason"] == "battery_low" for e in full["events"])

        def world(at: datetime | None, since: datetime = job.created) -> str:
            return f"{(at - since).total_seconds() * speed:7.0f}" if at else "      -"

        print(
            f"{job.id:<5}{'multi' if job.multifloor else 'single':<7}{full['robot_id'] or '-':<7}"
            f"{'yes' if stopped else 'no':<9}{world(assigned):>8}"
            f"  {world(job.pickup_at_submission)} / {world(job.picked_up)}"
            f"       {world(job.at_submission)} / {world(job.delivered)}"
            f"  at pick-up {world(job.at_pickup)}"
        )


def run(args: argparse.Namespace, folder: Path) -> None:
    robots = [f"{k + 1}{chr(ord('A') + k)}" for k in range(args.robots)]
    batteries = [95.0 - 10 * k for k in range(args.robots - 1)] + [args.low_battery]
    with Stack(folder) as stack:
        stack.env.update(
            {
                "LABFLEET_LIVE_VIEW_ENABLED": "false",
                "LABFLEET_ETA_MIN_CHANGE_S": f"{30 / args.speed:g}",
                "LABFLEET_MIN_BATTERY_PERCENT": "10",
            }
        )
        stack.start_fleet(robots, speed=args.speed, batteries=batteries)
        stack.wait_for(
            lambda: all(
                r["connected"] and r["status"] in ("idle", "charging") and r["map_version"]
                for r in stack.api("GET", "/robots")
            ),
            timeout=90,
        )
        tracked: dict[int, Tracked] = {}
        order: list[int] = []
        plan = workload(args.warmup + args.jobs)
        started = time.monotonic()
        next_burst = started
        while plan or any(
            j.status not in ("completed", "failed", "cancelled") for j in tracked.values()
        ):
            now = time.monotonic()
            if plan and now >= next_burst:
                for source, destination, multifloor in plan[: args.burst]:
                    answer = stack.api(
                        "POST", "/jobs", {"source": source, "destination": destination}
                    )
                    job = Tracked(answer["id"], multifloor, when(answer["created_at"]))
                    job.at_submission = when(answer["eta_delivery"])
                    job.pickup_at_submission = when(answer["eta_pickup"])
                    tracked[job.id] = job
                    order.append(job.id)
                plan = plan[args.burst :]
                next_burst = now + args.burst_every_s / args.speed
            poll(stack, tracked)
            if now - started > args.timeout_s:
                print(f"stopped after {args.timeout_s:.0f} s with jobs still open")
                break
            time.sleep(0.05)
        statuses = [tracked[i].status for i in order]
        print(
            f"{len(order)} jobs on {args.robots} robots (one at {args.low_battery:.0f} % charge), "
            f"sim speed {args.speed:g}x, bursts of {args.burst} every {args.burst_every_s:.0f} "
            f"world s: {statuses.count('completed')} completed, "
            f"{len(order) - statuses.count('completed')} not"
        )
        if args.verbose:
            details(stack, [tracked[i] for i in order], args.speed)
            print(f"\nlearned (GET /health): {stack.health()['eta']}")
        report(
            f"first {args.warmup} jobs (cold start)",
            [tracked[i] for i in order[: args.warmup]],
            args.speed,
        )
        report("the rest", [tracked[i] for i in order[args.warmup :]], args.speed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=24, help="measured jobs")
    parser.add_argument("--warmup", type=int, default=4, help="jobs reported apart")
    parser.add_argument("--burst", type=int, default=4)
    parser.add_argument("--burst-every-s", type=float, default=300.0, help="world seconds")
    parser.add_argument("--speed", type=float, default=10.0)
    parser.add_argument("--low-battery", type=float, default=16.0)
    parser.add_argument("--verbose", action="store_true", help="a line per job")
    parser.add_argument("--timeout-s", type=float, default=1800.0, help="real seconds")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run(args, Path(tmp))


if __name__ == "__main__":
    main()
