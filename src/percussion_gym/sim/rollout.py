"""One MuJoCo rollout, shared by the scenes' settling and the window runner (so that
neither imports the other)."""

from __future__ import annotations

import numpy as np

from percussion_gym.sim.ur3_model import import_mujoco


def rollout_steps(model, data, state0: np.ndarray, control: np.ndarray, control_spec, warmstart: np.ndarray | None):
    """``mujoco.rollout`` of one trajectory; returns (states, sensordata, final warm start)."""
    import_mujoco()  # a clear error when MuJoCo is missing
    from mujoco import rollout

    kwargs = {}
    if warmstart is not None:
        kwargs["initial_warmstart"] = warmstart[None]
    states, sensordata = rollout.rollout(model, data, state0[None], control[None], control_spec=int(control_spec), **kwargs)
    return states[0], sensordata[0], np.array(data.qacc_warmstart, copy=True)
