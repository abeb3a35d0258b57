"""How late a SiLA 2 client hears that its plate was delivered.

Runs the real stack (server, simulated robots and agents, `labfleet sila` in front of it),
submits transports one after the other with sila2's own client and prints, per transport
and as median/max, the time from the job's `delivered_at` to the moment the client holds
the Transport's result. The SiLA server polls each job at `LABFLEET_SILA_POLL_INTERVAL_S`
(default 1 s), so the lag is about half of that plus a REST call and two gRPC hops.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from datetime import UTC, datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sila2.client import SilaClient

from labfleet_cli.stack import Stack

ROBOTS = ["1A", "2B"]
TRANSPORTS = [("st_sample_prep", "st_centrifuge"), ("st_liquid_handler", "st_storage")]


def robots_idle(stack: Stack) -> bool:
    robots = stack.api("GET", "/robots")
    return len(robots) == len(ROBOTS) and all(
        r["connected"] and r["status"] in ("idle", "charging") for r in robots
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transports", type=int, default=6)
    parser.add_argument("--speed", type=float, default=25.0, help="simulation time factor")
    parser.add_argument("--poll", type=float, default=1.0, help="LABFLEET_SILA_POLL_INTERVAL_S")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as folder:
        run_dir = Path(folder) / "run"
        env = {"LABFLEET_SILA_POLL_INTERVAL_S": str(args.poll)}
        with Stack(run_dir, database_url=f"sqlite:///{run_dir / 'labfleet.db'}", env=env) as stack:
            stack.start_fleet(ROBOTS, speed=args.speed)
            stack.wait_for(lambda: robots_idle(stack), timeout=90)
            client = SilaClient("127.0.0.1", stack.start_sila(), insecure=True)
            lags = []
            for k in range(args.transports):
                source, destination = TRANSPORTS[k % len(TRANSPORTS)]
                transport = client.TransportService.Transport(source, destination, 5, "")
                for _ in transport.subscribe_to_intermediate_responses():
                    pass  # the updates end with the command
                heard = datetime.now(UTC)
                result = transport.get_responses()
                lags.append((heard - result.DeliveredAt).total_seconds())
                print(f"transport {k + 1}: job {result.JobId}, heard {lags[-1]:.2f} s late")
                stack.wait_for(lambda: robots_idle(stack), timeout=120)
            client.close()
    print(
        f"SiLA result after delivered_at (poll {args.poll:g} s, {len(lags)} transports): "
        f"median {statistics.median(lags):.2f} s, max {max(lags):.2f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
