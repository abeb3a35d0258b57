"""Map-file bombs against a real server: time, status, memory and /health while each is posted.

Starts `labfleet serve` (no live view), logs in as admin and posts each bomb of
`tests/bombs.py` to /map/import or /map/sheet, while a thread calls /health every 50 ms.
Prints per bomb: the HTTP status, seconds, the peak RSS of the server's process group
(server plus any worker it starts) above its level before, what the server keeps
afterwards, and /health p99 and max during the upload.

`--references` scales the YAML anchor bomb (the issue's file had 1,500; the unprotected
server needs about 3 GB per 1,000, so measure an old server with fewer).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from labfleet_cli.stack import Stack
from tests.bombs import xlsx_far_cell, xlsx_zip_bomb, yaml_anchor_bomb
from tests.integration.probes import HealthProbe, group_rss_mb


def post(stack: Stack, path: str, body: bytes, content_type: str) -> int:
    request = urllib.request.Request(stack.base_url + "/api/v1" + path, data=body, method="POST")
    request.add_header("Content-Type", content_type)
    request.add_header("Authorization", f"Bearer {stack.admin_token()}")
    try:
        with urllib.request.urlopen(request, timeout=600) as response:
            return response.status
    except urllib.error.HTTPError as exc:
        return exc.code


def multipart(name: str, content: bytes) -> tuple[bytes, str]:
    boundary = "labfleetbomb"
    body = (
        (
            f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="{name}"\r\n'
            "Content-Type: application/octet-stream\r\n\r\n"
        ).encode()
        + content
        + f"\r\n--{boundary}--\r\n".encode()
    )
    return body, f"multipart/form-data; boundary={boundary}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--references", type=int, default=1500, help="YAML bomb aliases")
    parser.add_argument("--only", help="run the bombs whose name contains this")
    args = parser.parse_args()
    bombs = [
        (
            f"YAML anchors 2000 x {args.references}",
            "/map/import",
            yaml_anchor_bomb(2000, args.references),
            "application/yaml",
        ),
        ("XLSX one cell at XFD5000", "/map/sheet", *multipart("far.xlsx", xlsx_far_cell())),
        ("XLSX zip bomb", "/map/sheet", *multipart("bomb.xlsx", xlsx_zip_bomb())),
    ]
    bombs = [b for b in bombs if not args.only or args.only in b[0]]
    with tempfile.TemporaryDirectory() as folder, Stack(Path(folder)) as stack:
        stack.env["LABFLEET_LIVE_VIEW_ENABLED"] = "false"
        stack.start_server()
        pgid = stack.processes["server"].pid
        stack.admin_token()
        print(
            f"{'bomb':32} {'bytes':>8} {'status':>6} {'s':>7} {'peak+MB':>8} "
            f"{'kept+MB':>8} {'health p99 s':>12} {'max s':>6} {'fail':>4}"
        )
        for name, path, body, content_type in bombs:
            time.sleep(1.0)
            before = group_rss_mb(pgid)
            with HealthProbe(stack.base_url, pgid) as watch:
                start = time.perf_counter()
                status = post(stack, path, body, content_type)
                seconds = time.perf_counter() - start
            time.sleep(1.0)
            kept = group_rss_mb(pgid) - before
            health = watch.latencies or [float("nan")]
            p99 = watch.p99()
            print(
                f"{name:32} {len(body):8d} {status:6d} {seconds:7.2f} "
                f"{watch.peak_mb - before:8.0f} {kept:8.0f} {p99:12.3f} "
                f"{max(health):6.3f} {watch.failures:4d}",
                flush=True,
            )


if __name__ == "__main__":
    main()
