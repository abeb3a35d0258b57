"""Which receiver URLs a webhook may have: http(s) only, and no private network by default.

A webhook makes the server send requests wherever an admin points it. Loopback, private,
link-local (cloud metadata at 169.254.169.254), multicast and reserved addresses are refused
unless `LABFLEET_WEBHOOK_ALLOW_PRIVATE` is set (a LIMS inside the lab's own network). The
check runs when the subscription is saved and again before every attempt (a name may
resolve elsewhere later).
"""

from __future__ import annotations

import asyncio
import ipaddress
import socket
from urllib.parse import urlsplit


class BadUrl(ValueError):
    """The URL may not be a webhook's; the message says why."""


def check_form(url: str) -> str:
    """The host of an http(s) URL with a host and no credentials in it, else BadUrl."""
    try:
        parts = urlsplit(url)
        parts.port  # noqa: B018 - raises ValueError for a bad port
    except ValueError as exc:
        raise BadUrl(f"not a URL: {exc}") from None
    if parts.scheme not in ("http", "https"):
        raise BadUrl(f"the scheme must be http or https, not {parts.scheme or 'none'!r}")
    if not parts.hostname:
        raise BadUrl("the URL has no host")
    if parts.username or parts.password:
        raise BadUrl("the URL may not carry a user name or password")
    return parts.hostname


def refused_address(address: str) -> bool:
    """True for an address a webhook may not reach without the private-network setting."""
    ip = ipaddress.ip_address(address.split("%", 1)[0])
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return not ip.is_global or ip.is_multicast


def _addresses(infos: list[tuple[object, ...]]) -> list[str]:
    return sorted({str(info[4][0]) for info in infos})  # type: ignore[index]


def check_addresses(host: str, addresses: list[str], allow_private: bool) -> None:
    if not addresses:
        raise BadUrl(f"{host!r} does not resolve")
    if allow_private:
        return
    for address in addresses:
        if refused_address(address):
            raise BadUrl(
                f"{host!r} is {address}, a private-network address "
                "(allowed only with LABFLEET_WEBHOOK_ALLOW_PRIVATE)"
            )


def check(url: str, allow_private: bool) -> None:
    """Refuse (BadUrl) a URL a webhook may not have; resolves its host (blocking).

    A name that does not resolve yet is accepted: its deliveries fail (logged, retried)
    until it does, and each attempt checks the addresses again.
    """
    host = check_form(url)
    try:
        infos = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)
    except OSError:
        return
    check_addresses(host, _addresses(infos), allow_private)  # type: ignore[arg-type]


def _literal(host: str) -> list[str] | None:
    """[host] if it is an IP address (nothing to resolve), else None."""
    try:
        return [str(ipaddress.ip_address(host))]
    except ValueError:
        return None


async def check_async(url: str, allow_private: bool) -> None:
    """As `check`, resolving on the event loop's resolver (for the sender)."""
    host = check_form(url)
    literal = _literal(host)
    if literal is not None:
        check_addresses(host, literal, allow_private)
        return
    try:
        infos = await asyncio.get_running_loop().getaddrinfo(host, None, type=socket.SOCK_STREAM)
    except OSError as exc:
        raise BadUrl(f"{host!r} does not resolve: {exc}") from None
    check_addresses(host, _addresses(infos), allow_private)  # type: ignore[arg-type]
