"""Impact extraction on real MuJoCo contacts: the drop test."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

from percussion_gym.sim.events import BOTTOM  # noqa: E402
from percussion_gym.sim.impacts import impacts_of_window  # noqa: E402
from percussion_gym.sim.runner import ShakerSim  # noqa: E402
from percussion_gym.sim.scene import scene_info, target_scene  # noqa: E402


def test_drop_on_the_bottom_gives_the_impulse_m_delta_v():
    model = target_scene(n_seeds=1)
    info = scene_info(model)
    sim = ShakerSim(model)
    sim.reset(np.random.default_rng(0), settle_s=0.0)
    sim.place_seeds([[0.0, 0.0, info.floor_z_m + info.seed_radius_m + 0.05]])
    record = sim.run_window(np.array([0.0, 0.3]), poses=np.tile([0, 0, 0, 1.0, 0, 0, 0], (2, 1)))
    events = impacts_of_window(model, record)
    assert len(events) >= 2 and events.surface[0] == BOTTOM
    vz = record.seed_vel_m_s[:, 0, 2]
    first = int(np.argmin(vz))
    v_in, v_out = -vz[first], np.max(vz[first : first + 40])
    mass = model.body_mass[info.seed_body[0]]
    assert events.impulse_ns[0] == pytest.approx(mass * (v_in + v_out), rel=0.10)
    assert events.normal_speed_m_s[0] == pytest.approx(v_in, rel=0.10)
    assert events.time_s[0] == pytest.approx(np.sqrt(2 * 0.05 / 9.81), abs=0.01)
