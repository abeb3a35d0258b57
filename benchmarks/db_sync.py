"""Cost of SQLite synchronous=FULL against NORMAL on job inserts (one commit per job).

Each job is written as the hub writes a new one: the job row and its `created` event in one
transaction. Prints commits per second and the p50/p99 commit time for each setting, on a
database in `--dir` (default ./var/bench, where the server keeps its database: the disk
that matters, not a tmpfs).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from backend.db.migrate import upgrade_head
from backend.db.models import JobEventRow, JobRow
from backend.db.session import make_engine, make_session_factory


def run(folder: Path, synchronous: str, jobs: int) -> list[float]:
    url = f"sqlite:///{folder / f'sync-{synchronous.lower()}.db'}"
    upgrade_head(url)
    sessions = make_session_factory(make_engine(url, synchronous))
    times = []
    for k in range(jobs):
        start = time.perf_counter()
        with sessions.begin() as session:
            job = JobRow(source="st_sample_prep", destination="st_sealer", note=f"bench {k}")
            session.add(job)
            session.flush()
            session.add(JobEventRow(job_id=job.id, seq=1, kind="created", detail="by bench"))
        times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=500)
    parser.add_argument("--dir", type=Path, default=Path("var/bench"))
    args = parser.parse_args()
    args.dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=args.dir) as folder:
        results = {s: run(Path(folder), s, args.jobs) for s in ("NORMAL", "FULL")}
    print(f"{args.jobs} job inserts, one commit each, on {args.dir.resolve()}")
    for name, times in results.items():
        ordered = sorted(times)
        p99 = ordered[int(0.99 * (len(ordered) - 1))]
        print(
            f"synchronous={name:6}  {len(times) / sum(times):7.0f} jobs/s  "
            f"p50 {statistics.median(times) * 1000:6.2f} ms  p99 {p99 * 1000:6.2f} ms"
        )
    normal, full = (statistics.median(results[s]) for s in ("NORMAL", "FULL"))
    print(f"FULL costs {(full - normal) * 1000:.2f} ms more per commit (x{full / normal:.1f})")


if __name__ == "__main__":
    main()
