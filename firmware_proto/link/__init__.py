"""The Link layer (asyncio allowed here, never in the sans-I/O core)."""

from firmware_proto.link.base import Link, LinkBroken, LinkClosed, LinkError, LinkUnavailable

__all__ = ["Link", "LinkBroken", "LinkClosed", "LinkError", "LinkUnavailable"]
