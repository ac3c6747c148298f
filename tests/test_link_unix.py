"""UnixLink's own behaviour: URL forms, a missing or dead socket, re-connection.

Its Link behaviour is the contract suite's (tests/test_link_contract.py, backend "unix");
re-connection after the server restarts is in tests/test_link_reconnect.py.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from firmware_proto.link import (
    BadLinkURL,
    LinkUnavailable,
    PortNotFound,
    UnixLink,
    known_schemes,
    open_link,
    parse_unix_url,
    register_scheme,
)


def test_parse_unix_url_forms() -> None:
    assert parse_unix_url("unix:///run/tilenet/t.sock") == "/run/tilenet/t.sock"
    assert parse_unix_url("UNIX://t.sock") == "t.sock"
    assert parse_unix_url("unix://@tilenet/t0") == "\x00tilenet/t0"
    assert "unix" in known_schemes()
    with pytest.raises(ValueError, match="built in"):
        register_scheme("unix", open_link)


@pytest.mark.parametrize("url", ["unix://", "unix:///tmp/t.sock?baud=9600", "unix:///a#b", "x://y"])
def test_bad_unix_urls_name_the_form(url: str) -> None:
    with pytest.raises(BadLinkURL) as caught:
        parse_unix_url(url)
    assert "unix://PATH" in caught.value.expected


@pytest.mark.asyncio
async def test_no_file_and_nobody_listening_are_port_not_found(tmp_path: Path) -> None:
    with pytest.raises(PortNotFound) as caught:
        await open_link(f"unix://{tmp_path}/none.sock")
    assert isinstance(caught.value, LinkUnavailable)
    assert "none.sock" in str(caught.value)
    stale = tmp_path / "stale.sock"
    server = await asyncio.start_unix_server(lambda r, w: None, stale)
    server.close()
    await server.wait_closed()
    assert stale.exists()  # the name is left behind, as by a crashed firmware
    with pytest.raises(PortNotFound):
        await open_link(f"unix://{stale}")
    with pytest.raises(BadLinkURL):
        await open_link("unix://", reconnect=True)  # never retried


@pytest.mark.asyncio
async def test_open_link_gives_a_unix_link(tmp_path: Path) -> None:
    path = tmp_path / "t.sock"
    server = await asyncio.start_unix_server(lambda r, w: None, path)
    async with server:
        link = await open_link(f"unix://{path}", max_frame=64)
        try:
            assert isinstance(link, UnixLink)
            assert (link.max_frame, link.url, link.is_open) == (64, f"unix://{path}", True)
        finally:
            await link.close()
