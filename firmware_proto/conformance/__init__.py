"""Protocol conformance suite for tile firmware — and its pytest plugin (this module).

Judge any endpoint that speaks docs/protocol.md from the wire alone::

    pytest -p firmware_proto.conformance --tile-port /dev/ttyACM0
    pytest -p firmware_proto.conformance --tile-port sim://4x4      # virtual time
    tilenet conformance --port socket://bench-pi:7000 --junit out/conformance.xml

The plugin is registered through the ``pytest11`` entry point under this
module's own name, so ``-p firmware_proto.conformance`` finds it already loaded
and does not register it twice. Without ``--tile-port`` it does nothing at all:
it adds its options and nothing else (no fixtures, no items), and importing it
imports neither pytest nor the cases.

Options: ``--tile-port URL`` (device path, pty path, ``serial://``,
``socket://host:port``, ``sim://RxC[?realtime=1]``), ``--tile-timeout S`` (first
reply timeout), ``--tile-baud N`` (UART rate of serial device URLs),
``--tile-root ROW,COL[,YAW]`` (what the USB tile is told at enumeration),
``--tile-grid RxC`` (expected size), ``--tile-time-scale F`` (multiplies every
case's time bound). ``sim://`` endpoints run under a ``looptime`` virtual-time
loop unless ``?realtime=1``; everything else in real time.

With ``--tile-port``, one pytest item per case is added to the session (ids
``tile-conformance::<case id>``, so ``-k bad_crc`` selects as usual); the
endpoint is opened once and kept open across the items. Fixtures for your own
tests: ``tile_port`` (the URL) and ``tile_suite_options``
(:class:`~firmware_proto.conformance.endpoint.SuiteOptions`); open an
:class:`~firmware_proto.conformance.endpoint.Endpoint` in an async test with
``async with open_endpoint(tile_suite_options) as endpoint:`` and call any case,
e.g. ``await framing.bad_crc(endpoint)`` — cases are plain async functions.

The CLI runner (:mod:`firmware_proto.conformance.runner`) needs no pytest.
"""

from __future__ import annotations

from typing import Any

__all__ = ["pytest_addoption", "pytest_configure"]

_PLUGIN_NAME = "firmware_proto.conformance.items"


def pytest_addoption(parser: Any) -> None:
    """Add the ``--tile-*`` options (the only thing the plugin does without --tile-port)."""
    group = parser.getgroup("tile-conformance", "tile firmware protocol conformance")
    group.addoption(
        "--tile-port",
        metavar="URL",
        default=None,
        help="run the protocol conformance suite against this endpoint "
        "(device path, pty, socket://host:port, sim://RxC[?realtime=1])",
    )
    group.addoption(
        "--tile-timeout",
        type=float,
        metavar="S",
        default=None,
        help="first reply timeout in seconds (default: the spec's ack timeout)",
    )
    group.addoption(
        "--tile-baud", type=int, metavar="N", default=None, help="UART baud for serial URLs"
    )
    group.addoption(
        "--tile-root",
        metavar="ROW,COL[,YAW]",
        default="0,0,0",
        help="coordinate and yaw given to the USB tile at enumeration",
    )
    group.addoption("--tile-grid", metavar="RxC", default=None, help="expected array size")
    group.addoption(
        "--tile-time-scale",
        type=float,
        metavar="F",
        default=1.0,
        help="multiply every case's time bound by F",
    )


def pytest_configure(config: Any) -> None:
    """With --tile-port: register the items/fixtures plugin. Without: nothing."""
    if not config.getoption("tile_port", default=None):
        return
    if config.pluginmanager.has_plugin(_PLUGIN_NAME):
        return
    from firmware_proto.conformance import _pytest_items

    config.pluginmanager.register(_pytest_items.ConformancePlugin(config), _PLUGIN_NAME)
