"""The servoj model: what it does to a command stream, when it rings, and its specs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from percussion_gym.errors import PercussionGymError
from percussion_gym.sim import controller as c


def _sine(rate_hz: float, frequency_hz: float, duration_s: float = 8.0, joint: int = 0):
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    command = np.zeros((t.size, 6))
    command[:, joint] = np.sin(2.0 * np.pi * frequency_hz * t)
    return t, command


def test_the_ideal_controller_plays_the_command_itself():
    t, command = _sine(125.0, 3.0)
    assert c.parse_controller("ideal") is None and c.parse_controller(None) is None
    np.testing.assert_array_equal(c.joint_motion(t, command, 125.0, None), command)


@pytest.mark.parametrize("spec, frequency_hz", [("servoj:125:0.1:300", 3.0), ("servoj:500:0.03:2000", 7.0),
                                                ("servoj:125:0.03:300", 2.5)])
def test_the_simulated_joint_follows_the_models_frequency_response(spec, frequency_hz):
    params = c.parse_controller(spec)
    t, command = _sine(params.rate_hz, frequency_hz)
    q = c.joint_motion(t, command, params.rate_hz, params)[:, 0]
    tail = t > 4.0  # past the start's transient
    expected = c.frequency_response(params, [frequency_hz])[0]
    fit = np.linalg.lstsq(np.column_stack([np.sin(2 * np.pi * frequency_hz * t[tail]),
                                           np.cos(2 * np.pi * frequency_hz * t[tail])]), q[tail], rcond=None)[0]
    measured = fit[0] + 1j * fit[1]  # q = Re(H) sin + Im(H) cos for a command sin
    assert abs(measured - expected) < 0.01 * abs(expected)
    assert np.all(c.joint_motion(t, command, params.rate_hz, params)[:, 1:] == 0)  # a joint not commanded stays


def test_the_low_frequency_delay_is_the_lookahead_less_the_loop_delay_plus_the_transport():
    for rate, lookahead, gain, command_delay in ((125, 0.1, 300, 0.0), (500, 0.03, 2000, 0.005), (500, 0.2, 100, 0.0)):
        params = c.ServojParams(rate, lookahead, gain, command_delay_s=command_delay)
        expected = lookahead - 1.0 / rate + command_delay
        assert abs(c.low_frequency_delay_s(params) - expected) < 0.003, (rate, lookahead, gain)
    # the public measurements (about 34 ms and 35 ms from command to actual, 4-6 ms of it transport)
    assert abs(c.low_frequency_delay_s(c.ServojParams(500, 0.03, 1200, command_delay_s=0.005)) - 0.034) < 0.006
    assert abs(c.low_frequency_delay_s(c.ServojParams(125, 0.03, 2000, command_delay_s=0.005)) - 0.035) < 0.006


def test_a_delay_inside_the_loop_can_ring_where_the_same_gains_without_it_do_not():
    outside = c.ServojParams(125, 0.03, 2000, gain_scale=3.0, loop_delay_s=0.0)
    inside = c.ServojParams(125, 0.03, 2000, gain_scale=3.0, loop_delay_s=0.008)
    assert c.is_stable(outside) and c.step_overshoot(outside) < 0.01 and not c.vibrates(outside)
    assert not c.is_stable(inside) and c.vibrates(inside)
    fast = c.parse_controller("servoj:125:0.03:2000")  # the drivers' fast setting, one cycle inside the loop
    assert c.response_peak_db(fast) > c.response_peak_db(c.ServojParams(125, 0.03, 2000, loop_delay_s=0.0))


def test_vibration_is_a_peak_or_an_overshoot():
    assert not c.vibrates(c.parse_controller("servoj:125:0.1:300"))  # URScript's default: smooth, slow
    short = c.parse_controller("servoj:125:0.03:300")  # a short lookahead at low gain: UR's warning
    assert c.response_peak_db(short) > c.VIBRATION_PEAK_DB and c.step_overshoot(short) > c.VIBRATION_OVERSHOOT
    assert c.vibrates(short)


def test_a_piece_played_in_windows_moves_as_played_at_once():
    params = c.ServojParams(125, (0.1, 0.05, 0.2, 0.03, 0.1, 0.1), (300, 1000, 100, 2000, 300, 300), command_delay_s=0.016)
    t = np.arange(0.0, 3.0, 1.0 / 125)
    rng = np.random.default_rng(0)
    command = np.cumsum(rng.normal(0.0, 0.01, (t.size, 6)), axis=0)
    whole = c.ServojController(params, command[0]).play(command)
    windowed = c.ServojController(params, command[0])
    parts = [windowed.play(command[a:b]) for a, b in ((0, 100), (100, 101), (101, t.size))]
    np.testing.assert_allclose(np.concatenate(parts), whole, rtol=0, atol=1e-12)
    assert not np.allclose(whole, command, atol=1e-3)  # it lags the command, each joint by its own settings


def test_specs_parse_and_bad_ones_are_named(tmp_path):
    assert c.parse_controller("servoj:500:0.03:2000") == c.ServojParams(500.0, 0.03, 2000.0)
    assert c.parse_controller({"rate_hz": 125, "lookahead_s": 0.1, "gain": [300] * 6}).gain == (300.0,) * 6
    params = c.ServojParams(125, 0.05, 500, gain_scale=2.0)
    path = tmp_path / "controller.json"
    path.write_text(json.dumps({"format": c.FORMAT, **params.as_dict()}))
    assert c.parse_controller(str(path)) == params
    assert c.parse_controller("servoj:125:0.1:300").name() == "servoj:125:0.1:300"
    for spec, match in [("servoj:200:0.1:300", "rate_hz"), ("servoj:125:0.01:300", "lookahead_s"),
                        ("servoj:125:0.1:5000", "gain"), ("servoj:125:0.1", "RATE:LOOKAHEAD:GAIN"),
                        ({"rate_hz": 125, "lookahead_s": 0.1, "gain": 300, "damping": 1}, "unknown fields"),
                        ({"rate_hz": 125, "lookahead_s": [0.1] * 5, "gain": 300}, "lookahead_s"),
                        ("servoj:125:nan:300", "lookahead_s"), (str(tmp_path / "none.json"), "no such file"),
                        ("fast", "expected 'ideal'")]:
        with pytest.raises(PercussionGymError, match=match):
            c.parse_controller(spec)
    (tmp_path / "other.json").write_text(json.dumps({"rate_hz": 125}))
    with pytest.raises(PercussionGymError, match="not a controller file"):
        c.parse_controller(str(tmp_path / "other.json"))


def test_commands_off_the_controllers_clock_are_refused():
    params = c.parse_controller("servoj:125:0.1:300")
    t, command = _sine(500.0, 1.0, 1.0)
    with pytest.raises(PercussionGymError, match="rate"):
        c.joint_motion(t, command, 500.0, params)
    with pytest.raises(PercussionGymError, match="0.008 s apart"):
        c.joint_motion(t, command, 125.0, params)


def test_the_observed_features_are_each_joints_delay_and_its_response_where_the_strokes_are():
    ideal = c.controller_features(None)
    np.testing.assert_array_equal(ideal, np.tile([0.0, 1.0, 0.0, 1.0, 0.0], (6, 1)))
    for spec in ("servoj:125:0.05:1000", "servoj:125:0.2:300"):
        params = c.parse_controller(spec)
        features = c.controller_features(params)
        assert features.shape == (6, c.N_CONTROLLER_FEATURES) and np.all(features == features[0])  # one setting
        response = c.frequency_response(params, np.array(c.OBSERVED_FREQUENCIES_HZ))
        np.testing.assert_allclose(features[0, 1::2], np.abs(response))
        np.testing.assert_allclose(np.exp(-2j * np.pi * features[0, 2::2]), response / np.abs(response), atol=1e-12)
        assert features[0, 0] == pytest.approx(c.low_frequency_delay_s(params) / c.CONTROLLER_DELAY_UNIT_S)
    # a longer lookahead lags more and passes less of a stroke: the phase lag is unwrapped, not folded
    fast, slow = (c.controller_features(c.parse_controller(s))[0] for s in ("servoj:125:0.05:1000", "servoj:125:0.2:300"))
    assert slow[0] > fast[0] and slow[3] < fast[3] and slow[2] > fast[2] > 0
    # a fitted file tells its own joints: a scaled gain on one joint changes that joint's response only
    fitted = c.controller_features(c.ServojParams(125.0, 0.1, 300.0, gain_scale=(1.0, 2.0, 1.0, 1.0, 1.0, 1.0)))
    assert not np.allclose(fitted[1], fitted[0]) and np.allclose(fitted[2:], fitted[0])
