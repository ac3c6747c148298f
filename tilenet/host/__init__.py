"""The host side of a tile array: enumeration, topology, commands by coordinate.

:class:`ArrayClient` (on top of :class:`firmware_proto.session.HostSession`) is
what the coordinator and the bring-up CLI use; :mod:`~tilenet.host.requests`
holds the requests as plain values and the outcomes of a cycle of them;
:mod:`~tilenet.host.topology` holds the pure judgement of what discovery found
(links OK, down, miswired).
"""

from tilenet.host.client import DEFAULT_RETRY, ArrayClient
from tilenet.host.requests import Outcome, TileRequest, Timeout, reply_or_raise
from tilenet.host.topology import (
    ArrayTopology,
    LinkRecord,
    LinkStatus,
    TileRecord,
    build_topology,
)

__all__ = [
    "DEFAULT_RETRY",
    "ArrayClient",
    "ArrayTopology",
    "LinkRecord",
    "LinkStatus",
    "Outcome",
    "TileRecord",
    "TileRequest",
    "Timeout",
    "build_topology",
    "reply_or_raise",
]
