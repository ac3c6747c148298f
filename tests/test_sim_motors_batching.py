"""The motor bank's batched command conversion and readings (sim.motors).

A driver's command is stored and converted to the shaft frame by the bank in
one vectorised step before it next integrates; readings are computed once per
step for the whole bank. These tests pin that the batching is invisible:
the same trajectory, bit for bit, as converting each command at once, in
every order of commands, calibration changes, energising and outside writes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.motors import SimMotorDriver, SimMotors
from tilenet.motor_driver import ENCODER_LSB, Calibration, joint_from_raw

ZERO = np.zeros(3)
TILES = 6  # 18 motors: the vectorised path (≤ 12 motors run on Python floats)
PERIOD = 1 / 250


def _bank(tiles: int = TILES) -> tuple[SimMotors, list[SimMotorDriver]]:
    rng = np.random.default_rng(7)
    bank = SimMotors(
        3 * tiles,
        start_angles=rng.uniform(0.1, 1.0, 3 * tiles),
        encoder_offset=rng.uniform(0.0, 2 * math.pi, 3 * tiles),
        encoder_direction=rng.choice([-1.0, 1.0], 3 * tiles),
    )
    drivers = [SimMotorDriver(bank, 3 * i) for i in range(tiles)]
    for drv in drivers:
        drv.energise(True, 0.0)
    return bank, drivers


def _script(eager: bool, tiles: int = TILES) -> np.ndarray:
    """Commands, calibration changes and de-energising, in a fixed order.

    ``eager``: read ``bank.target_shaft`` after every call, which applies each
    command at once (the public state is always up to date when read).
    """
    bank, drivers = _bank(tiles)
    rng = np.random.default_rng(11)
    cal = Calibration(zero_offset=(0.3, 6.0, 3.1), direction=(1, -1, 1))
    for k in range(1, 400):
        now = k * PERIOD
        for i, drv in enumerate(drivers):
            theta = rng.uniform(0.2, 1.0, 3)
            ff = rng.uniform(-0.5, 0.5, 3)
            drv.command(theta, ff, now)
            if eager:
                _ = bank.target_shaft
            if k == 100 and i == 1:
                drv.set_calibration(cal)  # after its command at this tick: the old one applies
            if k == 150 and i == 2:
                drv.energise(False, now)
            if k == 200 and i == 2:
                drv.energise(True, now)
            drv.read_angles(now)
    bank.advance(400 * PERIOD)
    return np.concatenate([bank.q, bank.w, bank.target_shaft, bank.integral])


@pytest.mark.parametrize("tiles", [3, TILES], ids=["floats", "vectorised"])
def test_batched_commands_give_the_same_trajectory_bit_for_bit(tiles: int) -> None:
    batched = _script(eager=False, tiles=tiles)
    np.testing.assert_array_equal(batched, _script(eager=True, tiles=tiles))


def test_a_driver_that_does_not_command_holds_while_the_others_move() -> None:
    bank, drivers = _bank()
    start = bank.q.copy()
    for k in range(1, 500):
        drivers[0].command(np.array([0.9, 0.9, 0.9]), ZERO, k * PERIOD)  # raw mode: shaft angles
    np.testing.assert_allclose(drivers[0].read_angles(2.0), [0.9] * 3, atol=2 * ENCODER_LSB)
    np.testing.assert_allclose(bank.q[3:], start[3:], atol=2 * ENCODER_LSB)


def test_a_command_uses_the_calibration_it_was_given_under() -> None:
    bank = SimMotors(3 * TILES)
    drv = SimMotorDriver(bank, 3)  # raw mode
    drv.energise(True, 0.0)
    drv.command(np.array([0.5, 0.5, 0.5]), ZERO, 0.0)
    drv.set_calibration(Calibration(zero_offset=(0.2, 0.2, 0.2), direction=(1, 1, 1)))
    # raw 0.5 was commanded; the new calibration must not reinterpret it
    np.testing.assert_allclose(drv.true_angles(2.0), [0.5] * 3, atol=2 * ENCODER_LSB)
    np.testing.assert_allclose(drv.read_angles(2.0), [0.3] * 3, atol=2 * ENCODER_LSB)


def test_a_command_before_de_energising_is_dropped_with_it() -> None:
    bank = SimMotors(3 * TILES, start_angles=[0.4] * (3 * TILES))
    drv = SimMotorDriver(bank, 0)
    drv.energise(True, 0.0)
    drv.command(np.array([1.0, 1.0, 1.0]), ZERO, 0.0)
    drv.energise(False, 0.0)
    drv.energise(True, 0.0)  # energising holds the measured angle, not the old command
    np.testing.assert_allclose(drv.true_angles(1.0), [0.4] * 3, atol=2 * ENCODER_LSB)


def test_readings_are_read_only_snapshots_of_their_step() -> None:
    _, drivers = _bank()
    drv = drivers[3]
    drv.command(np.array([0.9, 0.1, 0.5]), ZERO, 0.0)
    first = drv.read_angles(0.1)
    snapshot = first.copy()
    later = drv.read_angles(0.5)
    np.testing.assert_array_equal(first, snapshot)  # a later step does not change it
    assert not np.array_equal(later, snapshot)
    with pytest.raises(ValueError, match="read-only"):
        first[0] = 0.0
    # the reading is the single-turn encoder angle through the calibration
    np.testing.assert_allclose(
        later, joint_from_raw(drv.read_raw_angles(0.5), drv.calibration), atol=1e-12
    )


def test_moving_a_driver_to_a_new_bank_takes_its_calibration() -> None:
    cal = Calibration(zero_offset=(1.0, 2.0, 3.0), direction=(-1, 1, -1))
    old = SimMotors(9)
    drv = SimMotorDriver(old, 6, calibration=cal)
    new = SimMotors(9, encoder_offset=[0.5] * 9)
    drv.bank = new
    assert drv.bank is new
    np.testing.assert_allclose(
        drv.read_angles(0.0), joint_from_raw(drv.read_raw_angles(0.0), cal), atol=1e-12
    )
    with pytest.raises(ValueError, match="slice"):
        drv.bank = SimMotors(3)
