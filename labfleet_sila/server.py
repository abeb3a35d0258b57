"""The SiLA 2 server process: the TransportService feature on gRPC, TLS by default."""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
from dataclasses import dataclass
from pathlib import Path

from sila2.server import SilaServer

from labfleet_sila.generated.transportservice import TransportServiceFeature
from labfleet_sila.rrc import RrcClient
from labfleet_sila.settings import SilaSettings
from labfleet_sila.transport import TransportServiceImpl

log = logging.getLogger(__name__)
VERSION = "0.1"
# SiLA requires a vendor URL; the project has no public home page (".invalid" says so).
VENDOR_URL = "https://labfleet.invalid"


class TlsError(ValueError):
    """The TLS settings cannot be used (a file missing, only one of cert and key)."""


@dataclass(frozen=True)
class Tls:
    """What the gRPC server encrypts with: PEM key and certificate chain."""

    private_key: bytes
    cert_chain: bytes


def build_server(settings: SilaSettings, api_key: str) -> tuple[SilaServer, RrcClient]:
    """The SiLA server with the TransportService feature, talking to the RRC with `api_key`."""
    server = SilaServer(
        server_name=settings.server_name,
        server_type="LabFleetTransport",
        server_description="Plate transports by LabFleet's mobile robots across floors",
        server_version=VERSION,
        server_vendor_url=VENDOR_URL,
        server_uuid=settings.server_uuid,
        # Each running Transport holds one worker while it follows its job; one more than
        # the limit leaves room for the Robots poller.
        max_child_task_workers=settings.max_transports + 1,
    )
    rrc = RrcClient(
        settings.rrc_url,
        api_key,
        timeout_s=settings.request_timeout_s,
        patience_s=settings.patience_s,
    )
    server.set_feature_implementation(
        TransportServiceFeature, TransportServiceImpl(server, rrc, settings)
    )
    return server, rrc


def tls_material(settings: SilaSettings, server: SilaServer) -> Tls:
    """The site's certificate and key, or a self-signed pair made now whose certificate
    is written to `generated_cert_file` (clients trust it as their root certificate)."""
    cert, key = settings.tls_cert_file, settings.tls_key_file
    if (cert is None) != (key is None):
        raise TlsError("give both LABFLEET_SILA_TLS_CERT_FILE and LABFLEET_SILA_TLS_KEY_FILE")
    if cert is not None and key is not None:
        try:
            return Tls(private_key=key.read_bytes(), cert_chain=cert.read_bytes())
        except OSError as exc:
            raise TlsError(f"cannot read the TLS certificate or key: {exc}") from None
    from sila2.server.encryption import generate_self_signed_certificate

    private_key, cert_chain = generate_self_signed_certificate(server.server_uuid, settings.host)
    _write_public(settings.generated_cert_file, cert_chain)
    log.info("self-signed certificate written to %s", settings.generated_cert_file)
    return Tls(private_key=private_key, cert_chain=cert_chain)


def _check_port_free(host: str, port: int) -> None:
    """gRPC binds with SO_REUSEPORT: a second SiLA server on a taken port would start and
    share it silently. A plain bind tells (OSError: the port is in use)."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # past TIME_WAIT
        probe.bind((host, port))


def _write_public(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def serve(settings: SilaSettings, api_key: str) -> None:
    """Run until SIGTERM or SIGINT, then stop cleanly: running Transports end with an
    error (their jobs go on in the fleet) and the port is freed."""
    _check_port_free(settings.host, settings.port)
    server, rrc = build_server(settings, api_key)
    if settings.insecure:
        server.start_insecure(settings.host, settings.port, enable_discovery=settings.discovery)
    else:
        tls = tls_material(settings, server)
        server.start(
            settings.host,
            settings.port,
            private_key=tls.private_key,
            cert_chain=tls.cert_chain,
            enable_discovery=settings.discovery,
        )
    done = threading.Event()
    for stop_signal in (signal.SIGTERM, signal.SIGINT):
        signal.signal(stop_signal, lambda *_: done.set())
    scheme = "insecure" if settings.insecure else "TLS"
    print(
        f"SiLA 2 server {settings.server_name} ({server.server_uuid}) on "
        f"{settings.host}:{settings.port} ({scheme}), LabFleet at {settings.rrc_url}",
        flush=True,
    )
    try:
        done.wait()
    finally:
        server.stop(grace_period=2)
        rrc.close()
