"""`labfleet sila`: the SiLA 2 server, a client of the LabFleet server (docs/lims.md)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from pydantic import ValidationError


def add_sila_command(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "sila",
        help="run the SiLA 2 server (TransportService) in front of a LabFleet server",
        description="Serve the SiLA 2 TransportService feature; submits and follows jobs on "
        "the LabFleet server over its REST API with an API key (LABFLEET_SILA_API_KEY or "
        "--api-key-file). TLS by default; settings: LABFLEET_SILA_* (docs/lims.md).",
    )
    parser.add_argument("--rrc", metavar="URL", help="the LabFleet server, e.g. http://host:8000")
    parser.add_argument("--host", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, help="gRPC port (default 50052)")
    parser.add_argument(
        "--api-key-file", type=Path, help="file holding the API key (or LABFLEET_SILA_API_KEY)"
    )
    parser.add_argument(
        "--insecure", action="store_true", default=None, help="no TLS (localhost and tests only)"
    )
    parser.add_argument("--tls-cert", type=Path, help="PEM certificate chain")
    parser.add_argument("--tls-key", type=Path, help="PEM private key")
    parser.add_argument(
        "--discovery",
        action="store_true",
        default=None,
        help="announce the server by SiLA Server Discovery (mDNS) on the network",
    )
    parser.add_argument("--log-level", default="warning")
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from labfleet_sila.settings import SilaSettings, read_api_key

    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    given = {
        "rrc_url": args.rrc,
        "host": args.host,
        "port": args.port,
        "api_key_file": args.api_key_file,
        "insecure": args.insecure,
        "tls_cert_file": args.tls_cert,
        "tls_key_file": args.tls_key,
        "discovery": args.discovery,
    }
    try:
        settings = SilaSettings(**{k: v for k, v in given.items() if v is not None})
        api_key = read_api_key(settings)
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        print(f"labfleet sila: {problems}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"labfleet sila: {exc}", file=sys.stderr)
        return 2

    try:
        from labfleet_sila.server import TlsError, serve
    except ModuleNotFoundError as exc:
        print(
            f"labfleet sila: {exc.name} is not installed: pip install 'labfleet[sila]'",
            file=sys.stderr,
        )
        return 2

    try:
        serve(settings, api_key)
    except TlsError as exc:
        print(f"labfleet sila: {exc}", file=sys.stderr)
        return 2
    except (OSError, RuntimeError) as exc:  # the port is in use (grpc: RuntimeError)
        print(
            f"labfleet sila: cannot serve on {settings.host}:{settings.port}: {exc}",
            file=sys.stderr,
        )
        return 1
    return 0
