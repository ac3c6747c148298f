"""Where and how the NatNet client listens: :class:`NatNetConfig` and its URL form.

URL: ``natnet://HOST[:COMMAND_PORT]?key=value&...`` (all keys optional):

=============  =================================================================
``mode``       ``multicast`` (Motive's default) or ``unicast``
``local``      IPv4 address of the interface to use (multicast join, binds)
``group``      multicast group (239.255.42.99)
``data_port``  multicast: the data port to bind (1511); unicast: the local port
               of the one socket that commands and receives (0 = any)
``up``         Motive's up axis, ``y`` (default) or ``z``
``units``      what Motive streams, ``m`` (default) or ``mm``
``version``    ``MAJOR.MINOR`` (2.0–4.x): the stream version to parse frames with
               *until the server states its own*. The client always connects;
               the server's ``NAT_SERVERINFO`` (and, from NatNet 4 servers, the
               ``Bitstream`` reply) wins over it and the difference is logged.
               Without it, frames are not parsed until the server has answered.
``keepalive``  s between unicast keep-alives (1.0)
``retry``      s between connect attempts until the server answers (1.0)
``timeout``    s of silence after which tracking is STALE (0.25)
``ttl``        multicast TTL set on the command socket (0..255); kept for old URLs —
               the client itself sends no multicast
``calibration`` path of a calibration JSON written by ``CalibrationResult.save``
=============  =================================================================

``HOST`` is Motive's address; with none, multicast frames still arrive and the
client connects to the address they come from (Motive streams from the host it
runs on). Unicast needs the host.
"""

from __future__ import annotations

import ipaddress
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Literal
from urllib.parse import parse_qs, urlsplit

from tilenet.tracking.base import DEFAULT_TIMEOUT_S
from tilenet.tracking.errors import TrackerUrlError
from tilenet.tracking.natnet_types import NatNetVersion

__all__ = [
    "DEFAULT_COMMAND_PORT",
    "DEFAULT_DATA_PORT",
    "DEFAULT_MULTICAST_GROUP",
    "NatNetConfig",
    "parse_natnet_url",
]

DEFAULT_COMMAND_PORT = 1510
DEFAULT_DATA_PORT = 1511
DEFAULT_MULTICAST_GROUP = "239.255.42.99"


@dataclass(frozen=True, slots=True)
class NatNetConfig:
    """Where and how to listen. Ports are UDP ports; times are s; ``units`` is what Motive streams.

    ``version``: see the module doc — parse with it until the server answers.
    """

    host: str | None = None
    command_port: int = DEFAULT_COMMAND_PORT
    mode: Literal["multicast", "unicast"] = "multicast"
    local: str = "0.0.0.0"
    group: str = DEFAULT_MULTICAST_GROUP
    data_port: int | None = None  # None: 1511 for multicast, any free port for unicast
    up: Literal["y", "z"] = "y"
    units: Literal["m", "mm"] = "m"
    version: NatNetVersion | None = None
    keepalive_s: float = 1.0
    connect_retry_s: float = 1.0
    timeout_s: float = DEFAULT_TIMEOUT_S
    ttl: int | None = None  # multicast TTL for our own sends; tests use 0
    calibration: str | None = None  # path of a saved array_from_mocap transform

    @property
    def mm_per_unit(self) -> float:
        return 1000.0 if self.units == "m" else 1.0

    @property
    def bind_port(self) -> int:
        """Multicast: the data port bound; unicast: the command (and data) socket's port."""
        if self.data_port is not None:
            return self.data_port
        return DEFAULT_DATA_PORT if self.mode == "multicast" else 0


# ---- URL values, one converter per key ----------------------------------------------------


def _choice(*allowed: str) -> Callable[[str, str, str], str]:
    def convert(url: str, key: str, raw: str) -> str:
        value = raw.lower() if key == "up" else raw
        if value not in allowed:
            raise TrackerUrlError(url, key, " or ".join(repr(a) for a in allowed), raw)
        return value

    return convert


def _ipv4(url: str, key: str, raw: str) -> str:
    try:
        return str(ipaddress.IPv4Address(raw))
    except ValueError:
        raise TrackerUrlError(url, key, "an IPv4 address", raw) from None


def _group(url: str, key: str, raw: str) -> str:
    addr = _ipv4(url, key, raw)
    if not ipaddress.IPv4Address(addr).is_multicast:
        raise TrackerUrlError(url, key, "a multicast address 224.0.0.0/4", raw)
    return addr


def _port(url: str, key: str, raw: str) -> int:
    if not raw.isdigit() or int(raw) > 65535:
        raise TrackerUrlError(url, key, "a UDP port 0..65535", raw)
    return int(raw)


def _version(url: str, key: str, raw: str) -> NatNetVersion:
    bits = raw.split(".")
    expected = "MAJOR.MINOR, a NatNet stream version 2.0..4.x"
    if len(bits) < 2 or not all(b.isdigit() for b in bits[:2]):
        raise TrackerUrlError(url, key, expected, raw)
    version = (int(bits[0]), int(bits[1]))
    if not (2 <= version[0] <= 4 and version[1] <= 255):
        raise TrackerUrlError(url, key, expected, raw)
    return version


def _seconds(url: str, key: str, raw: str) -> float:
    try:
        value = float(raw)
    except ValueError:
        raise TrackerUrlError(url, key, "seconds > 0", raw) from None
    if not (value > 0 and math.isfinite(value)):
        raise TrackerUrlError(url, key, "seconds > 0", raw)
    return value


def _ttl(url: str, key: str, raw: str) -> int:
    if not raw.isdigit() or int(raw) > 255:
        raise TrackerUrlError(url, key, "a TTL 0..255", raw)
    return int(raw)


def _path(url: str, key: str, raw: str) -> str:
    if not raw:
        raise TrackerUrlError(url, key, "the path of a calibration JSON file", raw)
    return raw


#: URL key → (NatNetConfig field, converter).
_OPTIONS: dict[str, tuple[str, Callable[[str, str, str], Any]]] = {
    "mode": ("mode", _choice("multicast", "unicast")),
    "local": ("local", _ipv4),
    "group": ("group", _group),
    "data_port": ("data_port", _port),
    "up": ("up", _choice("y", "z")),
    "units": ("units", _choice("m", "mm")),
    "version": ("version", _version),
    "keepalive": ("keepalive_s", _seconds),
    "retry": ("connect_retry_s", _seconds),
    "timeout": ("timeout_s", _seconds),
    "ttl": ("ttl", _ttl),
    "calibration": ("calibration", _path),
}


def _looks_ipv4(host: str) -> bool:
    return all(part.isdigit() for part in host.split("."))


def parse_natnet_url(url: str) -> NatNetConfig:
    """Parse ``natnet://HOST[:PORT]?key=value&...`` into a :class:`NatNetConfig`.

    Raises :class:`TrackerUrlError` naming the field for anything unknown or bad.
    """
    parts = urlsplit(url)
    if parts.scheme != "natnet":
        raise TrackerUrlError(url, "scheme", "'natnet'", parts.scheme)
    try:
        port = parts.port
    except ValueError:
        raise TrackerUrlError(url, "port", "a UDP port 0..65535", parts.netloc) from None
    host = parts.hostname or None
    if host is not None and _looks_ipv4(host):
        host = _ipv4(url, "host", host)
    changes: dict[str, Any] = {}
    for key, values in parse_qs(parts.query, keep_blank_values=True).items():
        if key not in _OPTIONS:
            raise TrackerUrlError(url, key, "one of " + ", ".join(_OPTIONS), key)
        if len(values) != 1:
            raise TrackerUrlError(url, key, "one value", values)
        name, convert = _OPTIONS[key]
        changes[name] = convert(url, key, values[0])
    cfg = replace(NatNetConfig(host=host, command_port=port or DEFAULT_COMMAND_PORT), **changes)
    if cfg.mode == "unicast" and cfg.host is None:
        raise TrackerUrlError(url, "host", "the Motive host for unicast", None)
    return cfg
