"""The ``sim://ROWSxCOLS`` link scheme: a virtual array behind the host's USB Link.

Registered through the ``firmware_proto.links`` entry point, so ``open_link("sim://4x4")``
works wherever this package is installed::

    sim://ROWSxCOLS[?option=value&...]

Options (all optional): ``seed`` (int, fault and simulation seed, default 0),
``baud`` (bit/s of the tile-to-tile UARTs, default 1 000 000), ``latency`` (s, UART,
default 1e-6), ``usb_latency`` (s, host↔tile, default 125e-6), and the per-link fault
probabilities of :class:`sim.bus.FaultModel`: ``byte_error_rate`` (bit-flip
corruption), ``byte_drop_rate``, ``byte_insert_rate``, ``byte_gap_rate``,
``frame_drop_rate``, ``frame_delay_rate`` (and ``frame_delay_max`` in s), and
``strain_margin`` (the tiles' material strain margin, a fraction of L; default that of
:class:`tilenet.geometry.ArrayGeometry`).

Opening starts a :class:`sim.virtual_array.VirtualArray` through its hook
:func:`sim.virtual_array.open_sim_array_link` and returns the host's USB Link to it
(closing the link stops the array).
"""

from __future__ import annotations

import math
import re
import urllib.parse
from dataclasses import dataclass, field
from typing import Any

from firmware_proto.constants import DEFAULT_BAUD
from firmware_proto.link import BadLinkURL, Link
from sim.bus import UART_LATENCY, USB_LATENCY, FaultModel
from sim.virtual_array import open_sim_array_link

__all__ = ["MAX_SIDE", "SIM_FORM", "SimArraySpec", "open_sim_link", "parse_sim_url"]

#: Largest number of rows or columns a ``sim://`` URL accepts.
MAX_SIDE = 255

SIM_FORM = (
    "sim://ROWSxCOLS[?seed=N&baud=N&latency=S&usb_latency=S&byte_error_rate=P"
    "&byte_drop_rate=P&byte_insert_rate=P&byte_gap_rate=P&frame_drop_rate=P"
    "&frame_delay_rate=P&frame_delay_max=S&strain_margin=F] with 1 ≤ ROWS, COLS ≤ 255, e.g. sim://4x4"
)

# URL option → FaultModel field.
_FAULT_OPTIONS = {
    "byte_error_rate": "byte_corrupt_rate",
    "byte_drop_rate": "byte_drop_rate",
    "byte_insert_rate": "byte_insert_rate",
    "byte_gap_rate": "byte_gap_rate",
    "frame_drop_rate": "frame_drop_rate",
    "frame_delay_rate": "frame_delay_rate",
    "frame_delay_max": "frame_delay_max",
}
_FLOAT_OPTIONS = ("latency", "usb_latency", "strain_margin")
_INT_OPTIONS = ("seed", "baud")


@dataclass(frozen=True)
class SimArraySpec:
    """What a ``sim://`` URL asks for: array size, link timing (s, bit/s) and faults."""

    rows: int
    cols: int
    seed: int = 0
    baud: int = DEFAULT_BAUD
    latency: float = UART_LATENCY
    usb_latency: float = USB_LATENCY
    faults: FaultModel = field(default_factory=FaultModel)
    strain_margin: float | None = None


def parse_sim_url(url: str) -> SimArraySpec:
    """Parse ``sim://ROWSxCOLS[?...]``; raise :class:`BadLinkURL` naming :data:`SIM_FORM`."""
    parts = urllib.parse.urlsplit(url)
    rows, cols = _array_size(url, parts)
    values, faults = _options(url, parts.query)
    if values.get("baud", 1) <= 0 or min(values.get(k, 0.0) for k in _FLOAT_OPTIONS) < 0:
        raise BadLinkURL(
            url, "baud must be > 0, latencies and strain_margin ≥ 0", expected=SIM_FORM
        )
    try:
        fault_model = FaultModel(**faults)
    except ValueError as exc:
        raise BadLinkURL(url, str(exc), expected=SIM_FORM) from exc
    return SimArraySpec(rows=rows, cols=cols, faults=fault_model, **values)


def _array_size(url: str, parts: urllib.parse.SplitResult) -> tuple[int, int]:
    """(rows, cols) of a ``sim://ROWSxCOLS`` URL."""
    if parts.scheme.lower() != "sim":
        raise BadLinkURL(url, "not a sim:// URL", expected=SIM_FORM)
    size = re.fullmatch(r"([0-9]+)[xX]([0-9]+)", parts.netloc)
    if size is None or parts.path not in ("", "/") or parts.fragment:
        raise BadLinkURL(url, f"bad array size {parts.netloc + parts.path!r}", expected=SIM_FORM)
    rows, cols = int(size.group(1)), int(size.group(2))
    if not (1 <= rows <= MAX_SIDE and 1 <= cols <= MAX_SIDE):
        raise BadLinkURL(url, f"array size {rows}x{cols} out of range", expected=SIM_FORM)
    return rows, cols


def _options(url: str, query_text: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(SimArraySpec fields, FaultModel fields) given in the URL's query."""
    values: dict[str, Any] = {}
    faults: dict[str, Any] = {}
    try:
        query = urllib.parse.parse_qs(query_text, keep_blank_values=True, strict_parsing=True)
    except ValueError as exc:
        if query_text:
            raise BadLinkURL(url, f"bad query ({exc})", expected=SIM_FORM) from exc
        query = {}
    for key, given in query.items():
        if len(given) != 1:
            raise BadLinkURL(url, f"option {key!r} given {len(given)} times", expected=SIM_FORM)
        if key not in _INT_OPTIONS and key not in _FLOAT_OPTIONS and key not in _FAULT_OPTIONS:
            raise BadLinkURL(url, f"unknown option {key!r}", expected=SIM_FORM)
        text = given[0]
        try:
            if key in _INT_OPTIONS:
                values[key] = int(text)
            elif key in _FLOAT_OPTIONS:
                values[key] = _finite(text)
            else:
                faults[_FAULT_OPTIONS[key]] = _finite(text)
        except ValueError as exc:
            raise BadLinkURL(url, f"bad value {key}={text!r} ({exc})", expected=SIM_FORM) from exc
    return values, faults


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError("not finite")
    return value


async def open_sim_link(url: str, **options: Any) -> Link:
    """The ``firmware_proto.links`` factory for ``sim://``: the host's USB Link to a virtual array.

    ``options`` are passed on to :func:`sim.virtual_array.open_sim_array_link`.
    """
    return await open_sim_array_link(parse_sim_url(url), **options)
