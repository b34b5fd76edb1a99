"""Off-screen pictures of a scene, and a fingerprint of a compiled model: the MuJoCo
calls the env needs besides the simulation itself."""

from __future__ import annotations

import hashlib

import numpy as np

from percussion_gym.sim.ur3_model import import_mujoco

FRAME_HEIGHT, FRAME_WIDTH = 240, 320  # pixels


class SceneCamera:
    """RGB frames of a model at a full physics state, from its ``front`` camera (the free
    camera if it has none). Needs an OpenGL backend (e.g. ``MUJOCO_GL=osmesa``)."""

    def __init__(self, model, height: int = FRAME_HEIGHT, width: int = FRAME_WIDTH):
        mujoco = import_mujoco()
        self.model = model
        self._renderer = mujoco.Renderer(model, height, width)
        self._data = mujoco.MjData(model)
        self._camera = "front" if any(model.camera(i).name == "front" for i in range(model.ncam)) else -1

    def frame(self, state: np.ndarray | None = None) -> np.ndarray:
        """(height, width, 3) uint8 at ``state`` (``mjSTATE_FULLPHYSICS``; None: the model's rest pose)."""
        mujoco = import_mujoco()
        data = self._data
        if state is None:
            mujoco.mj_resetData(self.model, data)
        else:
            mujoco.mj_setState(self.model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(self.model, data)
        self._renderer.update_scene(data, camera=self._camera)
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()


def model_fingerprint(model) -> str:
    """A hash of the whole compiled model (its binary MJB form, about 0.1 ms): a result
    computed on one model must not be reused after the model changed (gravity, torque
    limits, masses ...)."""
    mujoco = import_mujoco()
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return hashlib.sha1(buffer).hexdigest()
