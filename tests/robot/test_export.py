"""The exported URScript: servoj at exactly the settings the simulation plays, the commands
as the simulation streams them, each also in RTDE's output registers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from percussion_gym.errors import PercussionGymError
from percussion_gym.robot.export import resample_for_controller, urscript
from percussion_gym.sim.controller import EXPORT_DEFAULTS, FORMAT, ServojController, parse_controller

T = np.linspace(0.0, 1.0, 31)  # coarser than the servo grid: the interpolation matters
Q = 0.1 * np.sin(2 * np.pi * 2 * T)[:, None] * np.arange(1, 7)
QD = 0.1 * 2 * np.pi * 2 * np.cos(2 * np.pi * 2 * T)[:, None] * np.arange(1, 7)


def _sent(script: str) -> np.ndarray:
    return np.array([json.loads(line.strip()[5:-1]) for line in script.splitlines() if line.strip().startswith("send([")])


@pytest.mark.parametrize("name, line", [("cb3", "servoj(q, 0, 0, 0.0080, 0.05, 1000)"),
                                        ("e-series", "servoj(q, 0, 0, 0.0020, 0.03, 2000)"),
                                        ("servoj:125:0.1:300", "servoj(q, 0, 0, 0.0080, 0.1, 300)")])
def test_the_script_uses_the_controllers_rate_lookahead_and_gain(name, line):
    script = urscript(T, Q, controller=name)
    assert script.count(line) == 1 and "write_output_float_register(5, q[5])" in script
    params = parse_controller(name)
    assert _sent(script).shape == (int(round(params.rate_hz)) + 1, 6)  # one command per cycle over 1 s
    assert set(EXPORT_DEFAULTS) == {"cb3", "e-series"}


def test_with_velocities_the_commands_are_the_ones_the_simulation_streams():
    servo = ServojController(parse_controller("cb3"), Q[0], t0_s=0.0)
    sent_by_sim = []
    original = servo._run
    servo._run = lambda commands: (sent_by_sim.append(commands.copy()), original(commands))[1]
    servo.follow(T, Q, QD)
    np.testing.assert_allclose(_sent(urscript(T, Q, qd=QD)), np.vstack(sent_by_sim), atol=1e-6)  # 6 decimals printed
    # without velocities: a cubic spline, not the same stream
    assert np.max(np.abs(resample_for_controller(T, Q)[1] - np.vstack(sent_by_sim))) > 1e-6


def test_settings_a_ur_cannot_take_are_refused(tmp_path):
    with pytest.raises(PercussionGymError, match="ideal controller is not a UR setting"):
        urscript(T, Q, controller="ideal")
    fitted = tmp_path / "c.json"
    fitted.write_text(json.dumps({"format": FORMAT, "rate_hz": 125.0, "lookahead_s": 0.1,
                                  "gain": [300, 300, 300, 300, 300, 400]}))
    with pytest.raises(PercussionGymError, match="one lookahead and one gain"):
        urscript(T, Q, controller=str(fitted))
    fitted.write_text(json.dumps({"format": FORMAT, "rate_hz": 125.0, "lookahead_s": 0.1, "gain": 300,
                                  "gain_scale": [1.2] * 6}))
    assert "servoj(q, 0, 0, 0.0080, 0.1, 300)" in urscript(T, Q, controller=str(fitted))  # the model's scales stay home
