"""Property over a whole virtual array: random command streams from the host never
make any tile's motor driver receive a setpoint outside the θ limits.

Unlike the agent's own property test (one agent, frames injected directly),
these commands travel the wire: host → USB → forwarding and flooding → every
tile, unicast and broadcast, with stage/commit across tiles. Every setpoint each
driver receives is recorded (``record_setpoints``) and checked.
"""

from __future__ import annotations

import asyncio
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_proto import messages as m
from firmware_proto.addresses import BROADCAST, tile_address
from firmware_proto.enums import ConfigKey
from firmware_proto.header import Flags
from firmware_proto.session import HostSession
from sim.virtual_array import VirtualArray, VirtualArrayConfig, run_virtual
from tilenet.geometry import ArrayGeometry
from tilenet.host import DEFAULT_RETRY, ArrayClient

ROWS, COLS = 2, 3

_pose = st.tuples(
    st.floats(-math.pi, math.pi),
    st.floats(0.0, math.pi / 2),
    st.floats(0.0, 250.0),
    st.booleans(),
)
_body = st.one_of(
    _pose.map(lambda p: m.SetPose(*p)),
    _pose.map(lambda p: m.StagePose(*p, batch=7)),
    st.just(m.Commit(7, 0)),
    st.tuples(*[st.floats(-0.6, 1.8)] * 3).map(m.SetJointAngles),
    st.tuples(st.floats(0.0, 100.0), st.floats(0.0, 100.0)).map(lambda a: m.Vibrate(*a)),
    st.sampled_from([m.Hold(), m.Stop(), m.EmergencyStop(), m.Resume()]),
    st.tuples(st.sampled_from([ConfigKey.VEL_MAX, ConfigKey.ACC_MAX]), st.floats(0.01, 50.0)).map(
        lambda kv: m.SetConfig(*kv)
    ),
)
_target = st.one_of(
    st.tuples(st.integers(0, ROWS - 1), st.integers(0, COLS - 1)),
    st.just(None),  # broadcast
)
_stream = st.lists(st.tuples(st.floats(0.0, 0.25), _target, _body), min_size=1, max_size=12)


async def _run(
    stream: list[tuple[float, tuple[int, int] | None, m.Body]],
) -> tuple[dict[tuple[int, int], np.ndarray], float, float]:
    # A generous strain margin: otherwise most random moves are refused for the
    # material's sake and the limits would hardly be exercised.
    geom = ArrayGeometry(rows=ROWS, cols=COLS, strain_margin=2.0)
    # Every tile ticks every period (no quiescence): each setpoint it is given is logged.
    cfg = VirtualArrayConfig(array=geom, record_setpoints=True, quiescent=False)
    async with (
        VirtualArray(ROWS, COLS, cfg) as va,
        HostSession(va.host, retry=DEFAULT_RETRY) as session,
    ):
        client = ArrayClient(session, grid=(ROWS, COLS))
        await client.enumerate()
        for delay, target, body in stream:
            dst = BROADCAST if target is None else tile_address(*target)
            flags = Flags.NONE if target is None else Flags.ACK_REQUESTED
            await session.send(session.make(body, dst=dst, flags=flags))
            await asyncio.sleep(delay)
        await asyncio.sleep(0.6)  # let the last motion play out
        handler_errors = sum(a.counters.handler_errors for _, a in va.tiles())
        assert handler_errors == 0
        tile = va.geometry.tile
        logs = {rc: np.array(log) for rc, log in va.setpoint_log.items()}
        return logs, tile.theta_min, tile.theta_max


@settings(max_examples=10)
@given(_stream)
def test_no_tile_ever_receives_a_setpoint_outside_the_theta_limits(
    stream: list[tuple[float, tuple[int, int] | None, m.Body]],
) -> None:
    logs, lo, hi = run_virtual(lambda: _run(stream))
    assert set(logs) == {(r, c) for r in range(ROWS) for c in range(COLS)}
    for rc, log in logs.items():
        assert len(log) > 100, rc  # every tile ticked through the whole run
        theta = log[:, 1:]
        assert np.isfinite(theta).all(), rc
        assert theta.min() >= lo - 1e-9, (rc, theta.min(), lo)
        assert theta.max() <= hi + 1e-9, (rc, theta.max(), hi)
