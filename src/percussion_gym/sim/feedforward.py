"""The UR3's torque feedforward: the inverse dynamics of the joint reference.

The PD servo of ``ur3.xml`` (kp, kv with the reference velocity fed forward) is an
11-32 Hz loop. Without the torque the reference's acceleration needs, it lags and rounds
off the sharp reversals of a shake: on samba the caxixi left the commanded path by 0.44 mm
RMS (1.6 mm peak, 0-20 Hz), its p99 acceleration fell from 70 to 31 m/s², and the sound
from 0.96 to 0.87 (docs/results/reach.md, "Where the gap comes from"). This module makes the
simulated servos follow a joint motion closely: it models a well-tuned joint servo, not the UR
controller's servoj, which smooths and delays the streamed commands before the joints move
(that is :mod:`percussion_gym.sim.controller`; the env's ``controller`` setting plays the
program through it, and these servos then follow its motion). Whether a real UR's joint
servo tracks this closely is a hypothesis: UR publishes no figure.

A scene built with ``feedforward=True`` (:func:`percussion_gym.sim.scene.robot_scene`)
has six more actuators, plain motors named ``<joint>_feedforward`` (ctrl = N m). The
runner fills them with :meth:`InverseDynamics.torques` of the window's reference:
``M(q) qdd + c(q, qd) + b qd`` (inertia with the armature and the mounted caxixi,
Coriolis and centrifugal terms, joint damping) at the reference's samples, interpolated
linearly to the physics steps. Gravity is not in it: the model's ``actuatorgravcomp``
already carries it. The joint's ``actuatorfrcrange`` clamps the sum of all its actuators,
so the torque limits hold as before and the torque sensors report the total.
"""

from __future__ import annotations

import copy

import numpy as np

from percussion_gym.sim.ur3_model import ARM_JOINTS, dof_indices, import_mujoco, qpos_indices

SUFFIX = "_feedforward"
FEEDFORWARD_ACTUATORS: tuple[str, ...] = tuple(j.removesuffix("_joint") + SUFFIX for j in ARM_JOINTS)


def add_feedforward_actuators(spec) -> None:
    """Add the six torque motors (``FEEDFORWARD_ACTUATORS``, ctrl = N m, unlimited: the
    joints' ``actuatorfrcrange`` clamps the sum) to an ``MjSpec`` of the UR3."""
    mujoco = import_mujoco()
    for joint, name in zip(ARM_JOINTS, FEEDFORWARD_ACTUATORS):
        actuator = spec.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        # set every field: an MjSpec actuator starts from the spec's default class, whose
        # <position> shortcut would make it a servo
        actuator.dyntype = mujoco.mjtDyn.mjDYN_NONE
        actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        actuator.biastype = mujoco.mjtBias.mjBIAS_NONE
        actuator.gainprm = [1.0] + [0.0] * 9
        actuator.biasprm = [0.0] * 10
        actuator.gear = [1.0, 0, 0, 0, 0, 0]
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        actuator.ctrlrange = [0.0, 0.0]


def ur3_with_feedforward():
    """The bare UR3 of ``ur3.xml`` (no instrument) with the feedforward motors: what
    ``refine``'s tracking check plays a program on when its env feeds the torque forward."""
    from percussion_gym.assets import asset_path

    mujoco = import_mujoco()
    spec = mujoco.MjSpec.from_file(str(asset_path("ur3_mjcf", "ur3.xml")))
    add_feedforward_actuators(spec)
    return spec.compile()


def feedforward_actuator_ids(model) -> np.ndarray | None:
    """Indices in ``data.ctrl`` of the torque feedforward motors, in UR joint order, or
    None for a model without them (``ur3.xml``, a scene built without ``feedforward``)."""
    mujoco = import_mujoco()
    ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in FEEDFORWARD_ACTUATORS], dtype=np.intp)
    if np.all(ids < 0):
        return None
    if np.any(ids < 0):
        missing = [n for n, i in zip(FEEDFORWARD_ACTUATORS, ids) if i < 0]
        raise ValueError(f"the model has some feedforward actuators but not {', '.join(missing)}")
    return ids


class InverseDynamics:
    """The arm's joint torques for a reference, without gravity (a copy of ``model`` with
    gravity, contacts and constraints off; the seeds are not part of the arm). The base's
    pose does not enter: with no gravity, a fixed base's placement changes no torque."""

    def __init__(self, model):
        mujoco = import_mujoco()
        self._mujoco = mujoco
        self.model = copy.copy(model)
        self.model.opt.gravity[:] = 0.0
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self.data = mujoco.MjData(self.model)
        self._qadr, self._dadr = qpos_indices(self.model), dof_indices(self.model)

    def torques(self, t_s: np.ndarray, q_rad: np.ndarray, qd_rad_s: np.ndarray) -> np.ndarray:
        """(N, 6) N m at the reference's samples: ``q_rad``, ``qd_rad_s`` (N, 6) at times
        ``t_s`` (N,), the acceleration by finite differences of ``qd_rad_s``."""
        t = np.asarray(t_s, dtype=np.float64)
        q, qd = np.asarray(q_rad, dtype=np.float64), np.asarray(qd_rad_s, dtype=np.float64)
        qdd = np.gradient(qd, t, axis=0) if t.size > 1 else np.zeros_like(qd)
        data, tau = self.data, np.empty_like(q)
        data.qvel[:] = 0.0
        data.qacc[:] = 0.0
        for k in range(t.size):
            data.qpos[self._qadr] = q[k]
            data.qvel[self._dadr] = qd[k]
            data.qacc[self._dadr] = qdd[k]
            self._mujoco.mj_inverse(self.model, data)
            tau[k] = data.qfrc_inverse[self._dadr]
        return tau
