"""The conformance cases, one module per spec area; importing this package registers them.

Order matters only for time: every case restores the endpoint, but the
heartbeat case runs last so a firmware whose watchdog stays armed after
Resume cannot disturb the cases after it.
"""

from __future__ import annotations

from firmware_proto.conformance.cases import (  # noqa: F401  (registration by import)
    answers,
    bodies,
    commands,
    drops,
    enumeration,
    faults,
    framing,
    identity,
    look_ahead,
    motion,
    reliability,
    routing,
    settings,
    strain,
    streaming,
    watchdog,
)
