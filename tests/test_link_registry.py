"""open_link's scheme registry: built-in serial schemes, register_scheme, entry points."""

from __future__ import annotations

from importlib import metadata
from typing import Any

import pytest
from link_pty import PtyPeer

from firmware_proto.link import (
    ENTRY_POINT_GROUP,
    Link,
    LinkUnavailable,
    PortNotFound,
    SerialLink,
    UnknownLinkScheme,
    known_schemes,
    open_link,
    register_scheme,
    registry,
    scheme_of,
)


class _Opened(Exception):
    """Raised by the test factory to show it was reached with the right arguments."""

    def __init__(self, url: str, options: dict[str, Any]) -> None:
        self.url = url
        self.options = options


async def _factory(url: str, **options: Any) -> Link:
    raise _Opened(url, options)


def test_scheme_of() -> None:
    assert scheme_of("/dev/ttyACM0") is None
    assert scheme_of("COM3") is None
    assert scheme_of("Socket://h:1") == "socket"
    assert scheme_of("sim://4x4?seed=1") == "sim"


@pytest.mark.asyncio
async def test_plain_path_opens_serial_link() -> None:
    peer = PtyPeer()
    try:
        link = await open_link(peer.path)
        assert isinstance(link, SerialLink)
        await link.close()
        link = await open_link(f"serial://{peer.path}?baud=115200")
        assert isinstance(link, SerialLink)
        await link.close()
    finally:
        peer.close()


@pytest.mark.asyncio
async def test_register_scheme_dispatches_with_options(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(registry, "_registered", {})
    register_scheme("testlink", _factory)
    assert "testlink" in known_schemes()
    with pytest.raises(_Opened) as caught:
        await open_link("testlink://x/y", speed=3)
    assert (caught.value.url, caught.value.options) == ("testlink://x/y", {"speed": 3})
    with pytest.raises(ValueError, match="already registered"):
        register_scheme("testlink", _factory)
    with pytest.raises(ValueError, match="built in"):
        register_scheme("socket", _factory)


@pytest.mark.asyncio
async def test_unknown_scheme_lists_known() -> None:
    with pytest.raises(UnknownLinkScheme) as caught:
        await open_link("nosuch://thing")
    err = caught.value
    assert isinstance(err, LinkUnavailable)
    assert err.scheme == "nosuch"
    assert {"serial", "socket"} <= set(err.known)
    assert "socket://" in str(err)


@pytest.mark.asyncio
async def test_entry_point_factory_loaded_and_failure_reported(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    good = metadata.EntryPoint("goodep", f"{__name__}:_factory", ENTRY_POINT_GROUP)
    bad = metadata.EntryPoint("badep", "no_such_module_xyz:factory", ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry, "_entry_points", lambda: {"goodep": good, "badep": bad})
    assert {"goodep", "badep"} <= set(known_schemes())
    with pytest.raises(_Opened):
        await open_link("goodep://a")
    with pytest.raises(LinkUnavailable, match="failed to load") as caught:
        await open_link("badep://a")
    assert isinstance(caught.value.__cause__, ImportError)


@pytest.mark.asyncio
async def test_missing_path_through_open_link(tmp_path: object) -> None:
    with pytest.raises(PortNotFound):
        await open_link(f"{tmp_path}/ttyNONE")
