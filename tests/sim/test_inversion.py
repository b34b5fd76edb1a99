"""The servoj model's inversion: commands whose motion follows a reference, within the
command speed and motion acceleration limits, from whatever state the controller is in."""

from __future__ import annotations

import copy

import numpy as np
import pytest

pytest.importorskip("clarabel")

from percussion_gym.errors import PercussionGymError  # noqa: E402
from percussion_gym.sim import controller as c  # noqa: E402
from percussion_gym.sim.inversion import LIMIT_MARGIN, invert  # noqa: E402

SPEED = np.full(6, 3.14)
ACCEL = np.full(6, 40.0)
SPECS = [c.parse_controller("servoj:125:0.05:1000"), c.parse_controller("servoj:125:0.1:300"),
         c.parse_controller("servoj:500:0.03:2000"),
         c.ServojParams(125.0, 0.05, 1000.0, loop_delay_s=0.016, command_delay_s=0.016)]  # delays of 2 cycles


def _motion(controller, commands):
    """The joints after each cycle and the cycles' accelerations, on a copy of ``controller``."""
    played = copy.deepcopy(controller)
    qs, _, accels = played._run(commands)
    return np.vstack([qs[1:], played.q]), accels


def _stroke(params, start_s=0.0, seconds=1.0, amplitude=0.05, frequency_hz=4.0):
    t = start_s + params.period_s * np.arange(1, int(seconds * params.rate_hz) + 1)
    return amplitude * np.sin(2 * np.pi * frequency_hz * t)[:, None] * np.linspace(0.5, 1.0, 6)


@pytest.mark.parametrize("params", SPECS, ids=lambda p: p.name()[:40])
def test_the_inversion_follows_a_stroke_the_plain_command_lags(params):
    servo = c.ServojController(params, np.zeros(6))
    reference = _stroke(params)
    commands = invert(servo, reference, ACCEL, SPEED)
    followed, accels = _motion(servo, commands)
    plain, _ = _motion(servo, reference)
    error, lag = (np.sqrt(np.mean((m - reference) ** 2)) for m in (followed, plain))
    assert error < lag / 5
    # within the limits: the commands' speed per cycle (from the last command sent) and the motion's acceleration
    steps = np.diff(np.vstack([servo.last_command(), commands]), axis=0) / params.period_s
    assert np.all(np.abs(steps) <= LIMIT_MARGIN * SPEED + 1e-6) and np.all(np.abs(accels) <= LIMIT_MARGIN * ACCEL + 1e-6)


@pytest.mark.parametrize("params", SPECS, ids=lambda p: p.name()[:40])
def test_a_reachable_motion_is_recovered_from_a_state_mid_stream(params):
    """A reference some gentle command stream makes from the present state (delay lines full of
    earlier commands and readings) is followed exactly: the QP's model of the state is the controller's."""
    servo = c.ServojController(params, np.zeros(6))
    servo.play(_stroke(params, seconds=0.3, amplitude=0.02))  # a history in the rings and the transport
    before = copy.deepcopy(servo)
    gentle = _stroke(params, start_s=0.3, seconds=0.5, amplitude=0.01, frequency_hz=1.0)
    reference, _ = _motion(servo, gentle)
    commands = invert(servo, reference, ACCEL, SPEED)
    followed, _ = _motion(servo, commands)
    assert np.max(np.abs(followed - reference)) < 1e-4  # (the smoothing term ρ‖Δc‖² costs ~1e-5 rad)
    for name in ("q", "qd", "time_s", "_seen_q", "_seen_qd", "_now", "_in_transport"):  # the controller is left as it was
        assert np.array_equal(getattr(servo, name), getattr(before, name)), name
    assert np.array_equal(servo.last_command(), before.last_command())


def test_tight_limits_bind_and_a_bad_reference_is_refused():
    params = SPECS[0]
    servo = c.ServojController(params, np.zeros(6))
    commands = invert(servo, _stroke(params, amplitude=0.3), ACCEL / 10, SPEED)
    _, accels = _motion(servo, commands)
    assert np.isclose(np.max(np.abs(accels)), LIMIT_MARGIN * 4.0, rtol=1e-3)  # at its limit, not beyond
    with pytest.raises(PercussionGymError, match=r"shaped \(N, 6\)"):
        invert(servo, np.zeros((10, 5)), ACCEL, SPEED)
    with pytest.raises(PercussionGymError, match="finite"):
        invert(servo, np.full((10, 6), np.nan), ACCEL, SPEED)


def test_rate_limiting_holds_each_step_and_leaves_slow_commands_alone():
    from percussion_gym.sim.inversion import rate_limited

    slow = np.cumsum(np.full((20, 6), 0.001), axis=0)
    np.testing.assert_array_equal(rate_limited(slow, np.zeros(6), np.full(6, 0.01)), slow)
    jump = np.ones((5, 6))
    limited = rate_limited(jump, np.zeros(6), np.full(6, 0.3))
    np.testing.assert_allclose(limited[:, 0], [0.3, 0.6, 0.9, 1.0, 1.0])


def test_a_state_too_fast_for_the_limits_gets_the_least_excess_not_an_error():
    """A joint already moving at 3 rad/s with 1 rad/s² allowed cannot stop within the limit:
    the QP still answers, over the limit only while it must be, then within it."""
    params = SPECS[0]
    servo = c.ServojController(params, np.zeros(6), qd0=np.full(6, 3.0))
    commands = invert(servo, np.zeros((60, 6)), np.full(6, 1.0), SPEED)
    _, accels = _motion(servo, commands)
    assert np.all(np.isfinite(commands))
    over = np.abs(accels[:, 0]) > LIMIT_MARGIN * 1.0 + 1e-6
    assert over[0] and not over[-10:].any()


def test_a_command_stream_is_projected_onto_the_limits_of_its_motion():
    from percussion_gym.sim.inversion import motion_within_limits

    params = SPECS[0]
    servo = c.ServojController(params, np.zeros(6))
    wild = _stroke(params, amplitude=0.2, frequency_hz=6.0)  # as commands: far over 10 rad/s² of motion
    tight = np.full(6, 10.0)
    assert not motion_within_limits(servo, wild, tight)
    projected = invert(servo, wild, tight, SPEED, follow="commands")
    assert motion_within_limits(servo, projected, tight)
    gentle = _stroke(params, amplitude=0.001, frequency_hz=1.0)  # within them already: itself
    assert motion_within_limits(servo, gentle, tight)
    np.testing.assert_allclose(invert(servo, gentle, tight, SPEED, follow="commands"), gentle, atol=1e-6)
