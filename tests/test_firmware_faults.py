"""The C core's motor fault rules use the Python agent's bounds (MOTOR_FAULT_LIMITS).

The rules themselves are unit-tested in C (``firmware/tests/test_core.c``,
``test_motor_watch_rules``) and judged end to end by the conformance cases
``faults.stall`` and ``faults.encoder`` against the host build (tests/test_firmware_host.py).
"""

from __future__ import annotations

import math
import re

from firmware_build import FIRMWARE

from tilenet.agent.motor_faults import MOTOR_FAULT_LIMITS
from tilenet.motor_driver import ENCODER_LSB

_HEADER = FIRMWARE / "core" / "tn_motor_faults.h"


def _defines() -> dict[str, float]:
    text = _HEADER.read_text(encoding="utf-8")
    found = re.findall(r"#define (TN_\w+) ([0-9.]+)[fu]?\b", text)
    return {name: float(value) for name, value in found}


def test_c_motor_fault_limits_are_the_python_ones() -> None:
    d = _defines()
    limits = MOTOR_FAULT_LIMITS
    assert d["TN_MAX_JOINT_SPEED"] == limits.max_joint_speed
    assert math.isclose(d["TN_ENCODER_SLACK_COUNTS"] * ENCODER_LSB, limits.encoder_slack)
    assert d["TN_STALL_ERROR"] == limits.stall_error
    assert d["TN_STALL_TIME_US"] == round(limits.stall_time * 1e6)
