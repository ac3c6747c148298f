"""sim.tracking.GroundTruthTracker and the ObjectTracker contract, in virtual time."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from sim.tracking import GroundTruthTracker
from tilenet.tracking import TrackerClosedError, TrackingState, TrackSample


class MovingObject:
    """x = 100 mm/s · t on the loop clock; reads the loop time like physics would."""

    def __call__(self) -> tuple[float, float, float, float]:
        t = asyncio.get_running_loop().time()
        return (100.0 * t, -20.0, 25.0, 0.5)


@pytest.mark.asyncio
@pytest.mark.looptime(start=0)
async def test_rate_and_exact_truth_without_noise() -> None:
    async with GroundTruthTracker(MovingObject(), rate_hz=100) as tracker:
        samples = [await tracker.sample() for _ in range(50)]
    times = np.array([s.time for s in samples])
    assert np.allclose(np.diff(times), 0.01)
    for s in samples:
        assert s.x == pytest.approx(100.0 * s.time)
        assert (s.y, s.z, s.yaw) == (-20.0, 25.0, 0.5)
        assert s.source_time == s.time


@pytest.mark.asyncio
@pytest.mark.looptime(start=0)
async def test_latency_is_a_delay_line() -> None:
    async with GroundTruthTracker(MovingObject(), rate_hz=100, latency_s=0.05) as tracker:
        await asyncio.sleep(0.5)
        latest = tracker.latest()
        assert latest is not None
        # Published at t, showing the object as it was at t − 50 ms.
        assert latest.source_time == pytest.approx(latest.time - 0.05)
        assert latest.x == pytest.approx(100.0 * (latest.time - 0.05))
        # Nothing came out during the first 50 ms.
        assert tracker.published == pytest.approx(0.5 * 100 + 1 - 5, abs=1)


@pytest.mark.asyncio
@pytest.mark.looptime(start=0)
async def test_noise_is_gaussian_and_seeded() -> None:
    def still() -> tuple[float, float, float]:
        return (10.0, 20.0, 30.0)

    async def run(seed: int) -> list[TrackSample]:
        async with GroundTruthTracker(still, noise_mm=2.0, seed=seed, rate_hz=200) as tracker:
            return [await tracker.sample() for _ in range(2000)]

    a, b, c = await run(1), await run(1), await run(2)
    assert [s.x for s in a] == [s.x for s in b]
    assert [s.x for s in a] != [s.x for s in c]
    xyz = np.array([s.position for s in a])
    assert np.allclose(xyz.mean(axis=0), [10.0, 20.0, 30.0], atol=0.2)
    assert np.allclose(xyz.std(axis=0), 2.0, rtol=0.1)


@pytest.mark.asyncio
@pytest.mark.looptime(start=0)
async def test_dropout_flagged_invalid_then_recovers() -> None:
    tracker = GroundTruthTracker(MovingObject(), rate_hz=100, dropouts=[(1.0, 1.5)])
    async with tracker:
        await asyncio.sleep(0.9)
        assert tracker.state() is TrackingState.OK
        await asyncio.sleep(0.3)  # t = 1.2
        assert tracker.state() is TrackingState.LOST
        lost = tracker.latest()
        assert lost is not None
        assert not lost.valid
        valid = tracker.latest_valid()
        assert valid is not None
        assert valid.time < 1.0
        await asyncio.sleep(0.4)  # t = 1.6
        assert tracker.state() is TrackingState.OK


@pytest.mark.asyncio
@pytest.mark.looptime(start=0)
async def test_silent_dropout_goes_stale_and_runtime_drop_out() -> None:
    tracker = GroundTruthTracker(MovingObject(), rate_hz=100, timeout_s=0.1)
    async with tracker:
        await asyncio.sleep(0.5)
        tracker.drop_out(1.0, mode="silent")
        await asyncio.sleep(0.05)
        assert tracker.state() is TrackingState.OK  # younger than the timeout
        await asyncio.sleep(0.1)
        assert tracker.state() is TrackingState.STALE
        await asyncio.sleep(1.0)
        assert tracker.state() is TrackingState.OK


@pytest.mark.asyncio
@pytest.mark.looptime(start=0)
async def test_state_fn_none_means_not_seen() -> None:
    visible = [True]

    def pose() -> tuple[float, float, float] | None:
        return (0.0, 0.0, 0.0) if visible[0] else None

    async with GroundTruthTracker(pose, rate_hz=50) as tracker:
        assert (await tracker.sample()).valid
        visible[0] = False
        await asyncio.sleep(0.1)
        assert tracker.state() is TrackingState.LOST


@pytest.mark.asyncio
@pytest.mark.looptime(start=0)
async def test_sample_skips_to_newest_and_timeout_at_call_site() -> None:
    async with GroundTruthTracker(MovingObject(), rate_hz=100) as tracker:
        first = await tracker.sample()
        await asyncio.sleep(0.105)  # ten samples published meanwhile
        second = await tracker.sample()
        assert second.time == pytest.approx(first.time + 0.1)
        assert tracker.published == 11
        tracker.drop_out(10.0, mode="silent")
        with pytest.raises(TimeoutError):
            async with asyncio.timeout(1.0):
                await tracker.sample()
        assert asyncio.get_running_loop().time() == pytest.approx(1.105)
    with pytest.raises(TrackerClosedError, match="closed"):
        await tracker.sample()


@pytest.mark.asyncio
async def test_not_started_and_bad_arguments() -> None:
    tracker = GroundTruthTracker(lambda: (0.0, 0.0, 0.0))
    with pytest.raises(TrackerClosedError, match="not started"):
        await tracker.sample()
    assert tracker.state() is TrackingState.NO_DATA
    with pytest.raises(ValueError, match="latency"):
        GroundTruthTracker(lambda: None, latency_s=-1)
    with pytest.raises(ValueError, match="end > start"):
        GroundTruthTracker(lambda: None, dropouts=[(2.0, 1.0)])
    with pytest.raises(ValueError, match="finite"):
        TrackSample(0.0, math.nan, 0.0, 0.0)


@pytest.mark.asyncio
@pytest.mark.looptime(start=0)
async def test_a_failing_state_fn_is_raised_from_the_with_block() -> None:
    def broken() -> tuple[float, float]:
        return (1.0, 2.0)  # wrong arity

    with pytest.raises(ExceptionGroup) as info:
        async with GroundTruthTracker(broken) as tracker:
            await asyncio.sleep(1.0)
    assert info.group_contains(ValueError, match="x, y, z")
    assert tracker.closed


@pytest.mark.asyncio
@pytest.mark.looptime(start=0)
async def test_body_exception_is_not_wrapped() -> None:
    async def body() -> None:
        async with GroundTruthTracker(MovingObject()):
            await asyncio.sleep(0.1)
            raise KeyError("from the body")

    with pytest.raises(KeyError):
        await body()


@pytest.mark.asyncio
@pytest.mark.looptime(start=0)
async def test_async_iteration_ends_on_close() -> None:
    async with GroundTruthTracker(MovingObject(), rate_hz=10) as tracker:
        got = []
        async for s in tracker:
            got.append(s)
            if len(got) == 3:
                await tracker.close()
    assert len(got) == 3
