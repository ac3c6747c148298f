"""Wire timing, commit synchronisation and retry schedule (pure arithmetic).

Commit synchronisation: a Commit broadcast is stored and forwarded hop by hop,
so the tile h links from the root receives it h·T_hop after the root, with
T_hop = frame_bytes·10/baud + hop_latency (one full frame time per
store-and-forward link plus processing). Each tile therefore starts its staged
move at::

    t_start = t_rx + start_delay − h·T_hop        (clamped at t_rx)

which puts every tile's start at the root's t_rx + start_delay, provided
start_delay ≥ max_h·T_hop (:func:`min_commit_delay_us`).

Heartbeats (:func:`next_beat_s`) run on a fixed grid of loop-time deadlines.
"""

from __future__ import annotations

import math

from firmware_proto.constants import BITS_PER_BYTE_8N1, DEFAULT_BAUD

__all__ = [
    "ACK_TIMEOUT_BASE_S",
    "DEFAULT_HOP_LATENCY_US",
    "MAX_RETRIES",
    "RETRY_BACKOFF",
    "ack_timeout_s",
    "commit_start_offset_us",
    "hop_time_us",
    "min_commit_delay_us",
    "next_beat_s",
    "retry_schedule",
    "wire_time_s",
]

#: Per-hop processing latency assumed by Commit compensation, µs (ConfigKey.HOP_LATENCY).
DEFAULT_HOP_LATENCY_US: float = 20.0
#: First ack timeout floor, s; grows with distance (ack_timeout_s).
ACK_TIMEOUT_BASE_S: float = 0.05
#: Retransmissions after the first send.
MAX_RETRIES: int = 3
#: Each retry waits RETRY_BACKOFF times longer than the previous.
RETRY_BACKOFF: float = 1.5


def wire_time_s(nbytes: int, baud: float = DEFAULT_BAUD) -> float:
    """Seconds to clock ``nbytes`` out at ``baud`` 8N1 (10 bit times per byte)."""
    return nbytes * BITS_PER_BYTE_8N1 / baud


def hop_time_us(
    frame_bytes: int, baud: float = DEFAULT_BAUD, hop_latency_us: float = DEFAULT_HOP_LATENCY_US
) -> float:
    """Store-and-forward time of one link for a frame of ``frame_bytes`` wire bytes, µs."""
    return frame_bytes * BITS_PER_BYTE_8N1 * 1e6 / baud + hop_latency_us


def commit_start_offset_us(
    start_delay_us: float,
    hops: int,
    frame_bytes: int,
    baud: float = DEFAULT_BAUD,
    hop_latency_us: float = DEFAULT_HOP_LATENCY_US,
) -> float:
    """Delay from a tile's receipt of a Commit to its start, µs (≥ 0)."""
    return max(0.0, start_delay_us - hops * hop_time_us(frame_bytes, baud, hop_latency_us))


def min_commit_delay_us(
    max_hops: int,
    frame_bytes: int,
    baud: float = DEFAULT_BAUD,
    hop_latency_us: float = DEFAULT_HOP_LATENCY_US,
) -> float:
    """Smallest start_delay that lets a tile ``max_hops`` links away start on time, µs."""
    return max_hops * hop_time_us(frame_bytes, baud, hop_latency_us)


def ack_timeout_s(
    hops: int,
    request_bytes: int,
    reply_bytes: int,
    baud: float = DEFAULT_BAUD,
    hop_latency_us: float = DEFAULT_HOP_LATENCY_US,
) -> float:
    """First ack timeout for a tile ``hops`` links from the root, s.

    ACK_TIMEOUT_BASE_S plus twice the store-and-forward round trip.
    """
    one_way = (hops + 1) * (
        hop_time_us(request_bytes, baud, hop_latency_us) + hop_time_us(reply_bytes, baud, 0.0)
    )
    return ACK_TIMEOUT_BASE_S + 2 * one_way * 1e-6


def retry_schedule(
    first_timeout_s: float, retries: int = MAX_RETRIES, backoff: float = RETRY_BACKOFF
) -> tuple[float, ...]:
    """Timeouts of the first send and each retry, s (e.g. 0.05, 0.075, 0.1125, 0.16875)."""
    return tuple(first_timeout_s * backoff**i for i in range(retries + 1))


def next_beat_s(first_s: float, period_s: float, after_s: float) -> float:
    """The first heartbeat deadline after ``after_s`` on the grid ``first_s + k·period_s``, s.

    The heartbeat rule (docs/protocol.md §8.2): beats are due at fixed loop-time
    deadlines; a sender that wakes late (a slow write, a loaded host) sends one
    beat and then waits for the next deadline still ahead, so missed beats are
    skipped, never sent in a burst, and the grid never drifts. The result is
    the smallest ``first_s + k·period_s`` (k ≥ 1) strictly greater than
    ``after_s``; a sender passes max(now, the deadline of the beat it just sent).
    """
    if not period_s > 0:
        raise ValueError(f"period_s must be > 0 s, got {period_s}")
    k = max(1, math.floor((after_s - first_s) / period_s) + 1)
    due = first_s + k * period_s
    while due <= after_s:  # floating-point edge: after_s just below a grid point
        k += 1
        due = first_s + k * period_s
    return due
