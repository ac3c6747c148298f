"""Open a Link by URL: a registry of URL schemes.

* A plain device path, ``serial://`` and ``socket://`` open a
  :class:`~firmware_proto.link.serial_link.SerialLink`; ``unix://`` a
  :class:`~firmware_proto.link.unix_link.UnixLink`. For these built-in schemes
  ``reconnect=True`` wraps the link in a
  :class:`~firmware_proto.link.reconnect.ReconnectingLink`.
* Other schemes come from :func:`register_scheme` (in-process) or from the entry-point
  group ``firmware_proto.links``: each entry point names an async factory
  ``(url: str, **options) -> Link``. The simulator registers ``sim`` this way::

      [project.entry-points."firmware_proto.links"]
      sim = "sim.link_scheme:open_sim_link"

An unknown scheme raises :class:`~firmware_proto.link.base.UnknownLinkScheme` (a
:class:`LinkUnavailable`) listing the known ones.
"""

from __future__ import annotations

import re
import urllib.parse
from collections.abc import Awaitable, Callable
from functools import partial
from importlib import metadata
from typing import Any, cast

from firmware_proto.link.base import Link, LinkUnavailable, UnknownLinkScheme
from firmware_proto.link.reconnect import ReconnectingLink, usb_serial_number_locator
from firmware_proto.link.serial_link import open_serial_link, parse_serial_url
from firmware_proto.link.unix_link import open_unix_link, parse_unix_url

__all__ = [
    "ENTRY_POINT_GROUP",
    "LinkFactory",
    "known_schemes",
    "open_link",
    "register_scheme",
    "scheme_of",
    "split_realtime",
]

ENTRY_POINT_GROUP = "firmware_proto.links"

#: An async factory ``(url, **options) -> Link``.
LinkFactory = Callable[..., Awaitable[Link]]

_SERIAL_SCHEMES = ("serial", "socket")
_BUILT_IN = (*_SERIAL_SCHEMES, "unix")
_registered: dict[str, LinkFactory] = {}
_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://")


def scheme_of(url: str) -> str | None:
    """The URL's scheme in lower case, or None for a plain device path."""
    match = _SCHEME.match(url)
    return match.group(1).lower() if match else None


def split_realtime(url: str) -> tuple[str, bool]:
    """(URL without the ``realtime`` query option, whether to run on the wall clock).

    ``realtime`` is ours, not the link's: ``sim://`` endpoints run in virtual time
    unless ``?realtime=1`` (or true/yes/on); every other URL is a real device in
    real time and is returned unchanged.
    """
    if scheme_of(url) != "sim":
        return url, True
    parts = urllib.parse.urlsplit(url)
    kept: list[tuple[str, str]] = []
    realtime = False
    for key, value in urllib.parse.parse_qsl(parts.query, keep_blank_values=True):
        if key == "realtime":
            realtime = value.strip().lower() in ("1", "true", "yes", "on")
        else:
            kept.append((key, value))
    return urllib.parse.urlunsplit(parts._replace(query=urllib.parse.urlencode(kept))), realtime


def register_scheme(name: str, factory: LinkFactory, *, replace: bool = False) -> None:
    """Register ``factory`` for ``name://`` URLs in this process."""
    key = name.lower()
    if not re.fullmatch(r"[a-z][a-z0-9+.-]*", key):
        raise ValueError(f"bad scheme name {name!r}: expected letters, digits, '+', '-', '.'")
    if key in _BUILT_IN:
        raise ValueError(f"scheme {key!r} is built in")
    if key in _registered and not replace:
        raise ValueError(f"scheme {key!r} is already registered (pass replace=True)")
    _registered[key] = factory


def _entry_points() -> dict[str, metadata.EntryPoint]:
    return {ep.name.lower(): ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def known_schemes() -> tuple[str, ...]:
    """Every scheme :func:`open_link` accepts, sorted (plain paths are always accepted)."""
    return tuple(sorted({*_BUILT_IN, *_registered, *_entry_points()}))


def _factory_for(url: str, scheme: str) -> LinkFactory:
    if scheme in _registered:
        return _registered[scheme]
    entry = _entry_points().get(scheme)
    if entry is None:
        raise UnknownLinkScheme(url, scheme, known_schemes())
    try:
        factory = entry.load()
    except Exception as exc:  # an entry point may fail to import in any way
        raise LinkUnavailable(
            url, f"the {scheme!r} link factory {entry.value!r} failed to load: {exc!r}"
        ) from exc
    return cast(LinkFactory, factory)


async def _open_built_in(url: str, scheme: str | None, options: dict[str, Any]) -> Link:
    """Open a device path, ``serial://``, ``socket://`` or ``unix://`` URL."""
    reconnect = bool(options.pop("reconnect", False))
    backoff = options.pop("backoff", None)
    relocate = None
    if scheme == "unix":
        parse_unix_url(url)  # a malformed URL fails here, never retried
        opener: Callable[[str], Awaitable[Link]] = partial(open_unix_link, **options)
    else:
        target = parse_serial_url(url)
        opener = partial(open_serial_link, **options)
        if reconnect and not target.is_socket:
            relocate = usb_serial_number_locator(target.pyserial_url)
    if not reconnect:
        return await opener(url)
    return await ReconnectingLink.open(url, opener, backoff=backoff, relocate=relocate)


async def open_link(url: str, **options: Any) -> Link:
    """Open the Link named by ``url``; ``options`` go to the scheme's factory.

    Serial options: ``baudrate`` (bit/s), ``exclusive`` (default True), ``max_frame``.
    Every built-in scheme (paths, ``serial``, ``socket``, ``unix``) also takes
    ``reconnect`` (default False) and ``backoff``. Raises a :class:`LinkUnavailable`
    subclass when the endpoint cannot be opened.
    """
    scheme = scheme_of(url)
    if scheme is None or scheme in _BUILT_IN:
        return await _open_built_in(url, scheme, dict(options))
    return await _factory_for(url, scheme)(url, **options)
