"""Helpers for NatNet tests over real loopback UDP sockets (127.0.0.1 only)."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Callable
from typing import Any

from tilenet.tracking import NatNetClient, TrackSample

LOCAL = "127.0.0.1"


async def wait_until(pred: Callable[[], bool], what: str, limit_s: float = 10.0) -> None:
    """Poll ``pred`` until true; fail naming ``what`` after ``limit_s`` s of the loop clock."""
    try:
        async with asyncio.timeout(limit_s):
            while not pred():  # noqa: ASYNC110 - polling a predicate over real sockets
                await asyncio.sleep(0.002)
    except TimeoutError:
        raise AssertionError(f"timed out waiting for {what}") from None


def free_udp_port() -> int:
    """A UDP port nothing listens on (bound and released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind((LOCAL, 0))
        return int(probe.getsockname()[1])


class RecordingClient(NatNetClient):
    """A NatNetClient that keeps every sample it publishes (``latest()`` keeps one)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.samples: list[TrackSample] = []

    def _publish(self, sample: TrackSample) -> None:
        self.samples.append(sample)
        super()._publish(sample)
