"""The MuJoCo UR3 (``assets/ur3_mjcf/ur3.xml``): loading, index helpers, flange pose.

The MJCF's world frame is the DH base frame (frame 0) and MuJoCo's joint angles are
the DH joint angles (same zero, same sign), so ``flange_pose`` at ``qpos = q`` is the
DH forward kinematics of ``q``. Control vector layout: ``ctrl[0:6] = q_ref`` (rad,
position actuators), ``ctrl[6:12] = qd_ref`` (rad/s, velocity actuators, fed
forward); see the comment at the top of ``ur3.xml`` for gains and limits.

MuJoCo is imported on first use, so importing this module costs nothing and works
without MuJoCo installed; the functions raise :class:`PercussionGymError` if it is
missing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from percussion_gym.assets import asset_path
from percussion_gym.errors import PercussionGymError

if TYPE_CHECKING:  # pragma: no cover
    import mujoco

ARM_JOINTS: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
POSITION_ACTUATORS: tuple[str, ...] = tuple(j.removesuffix("_joint") + "_position" for j in ARM_JOINTS)
VELOCITY_ACTUATORS: tuple[str, ...] = tuple(j.removesuffix("_joint") + "_velocity" for j in ARM_JOINTS)
TORQUE_SENSORS: tuple[str, ...] = tuple(j.removesuffix("_joint") + "_torque" for j in ARM_JOINTS)
CONTACT_SENSOR = "robot_contacts"
FLANGE_SITE = "flange"
TOOL_SITE = "tool"
TOOL_BODY = "tool"
UR3_XML = "ur3.xml"
SCENE_XML = "scene.xml"


def import_mujoco() -> Any:
    """Import MuJoCo or raise a :class:`PercussionGymError` that says how to get it."""
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise PercussionGymError(
            "the MuJoCo simulation needs the 'mujoco' package: pip install \"percussion-gym[sim]\""
        ) from exc
    return mujoco


def load_ur3(scene: bool = False) -> mujoco.MjModel:
    """Compile the UR3 model (``scene=False``) or the scene with floor, lights and camera."""
    mujoco = import_mujoco()
    path = asset_path("ur3_mjcf", SCENE_XML if scene else UR3_XML)
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo reports XML/compile errors as ValueError
        raise PercussionGymError(f"cannot compile {path}: {exc}") from exc


def _ids(model: mujoco.MjModel, objtype: Any, names: tuple[str, ...], what: str) -> np.ndarray:
    mujoco = import_mujoco()
    ids = np.array([mujoco.mj_name2id(model, objtype, name) for name in names], dtype=np.intp)
    missing = [name for name, i in zip(names, ids) if i < 0]
    if missing:
        raise PercussionGymError(f"the MuJoCo model has no {what} named {', '.join(missing)}")
    return ids


def joint_ids(model: mujoco.MjModel) -> np.ndarray:
    """MuJoCo joint ids of the six arm joints, in UR order (base to wrist 3)."""
    return _ids(model, import_mujoco().mjtObj.mjOBJ_JOINT, ARM_JOINTS, "joint")


def qpos_indices(model: mujoco.MjModel) -> np.ndarray:
    """Indices of the six arm joint angles in ``data.qpos``."""
    return model.jnt_qposadr[joint_ids(model)].astype(np.intp)


def dof_indices(model: mujoco.MjModel) -> np.ndarray:
    """Indices of the six arm joint velocities in ``data.qvel`` (and qfrc_* arrays)."""
    return model.jnt_dofadr[joint_ids(model)].astype(np.intp)


def position_actuator_ids(model: mujoco.MjModel) -> np.ndarray:
    """Indices in ``data.ctrl`` of the position actuators (ctrl = q_ref, rad)."""
    return _ids(model, import_mujoco().mjtObj.mjOBJ_ACTUATOR, POSITION_ACTUATORS, "actuator")


def velocity_actuator_ids(model: mujoco.MjModel) -> np.ndarray:
    """Indices in ``data.ctrl`` of the velocity actuators (ctrl = qd_ref, rad/s)."""
    return _ids(model, import_mujoco().mjtObj.mjOBJ_ACTUATOR, VELOCITY_ACTUATORS, "actuator")


def torque_limits_nm(model: mujoco.MjModel) -> np.ndarray:
    """Per-joint actuator torque limit (N·m): the upper ``actuatorfrcrange``, inf if unlimited."""
    jid = joint_ids(model)
    limits = np.abs(model.jnt_actfrcrange[jid]).max(axis=1).astype(np.float64)
    limits[~model.jnt_actfrclimited[jid].astype(bool)] = np.inf
    return limits


def speed_limits_rad_s(model: mujoco.MjModel) -> np.ndarray:
    """Per-joint speed limit (rad/s) as encoded in the velocity actuators' ctrlrange."""
    aid = velocity_actuator_ids(model)
    limits = np.abs(model.actuator_ctrlrange[aid]).max(axis=1).astype(np.float64)
    limits[~model.actuator_ctrllimited[aid].astype(bool)] = np.inf
    return limits


def site_id(model: mujoco.MjModel, name: str = FLANGE_SITE) -> int:
    """Id of a site (``flange`` by default)."""
    return int(_ids(model, import_mujoco().mjtObj.mjOBJ_SITE, (name,), "site")[0])


def flange_pose(model: mujoco.MjModel, data: mujoco.MjData, site: str = FLANGE_SITE) -> np.ndarray:
    """4×4 pose of the flange (DH frame 6) in the world (= DH base) frame, from ``data``.

    Reads ``data.site_xpos``/``site_xmat`` as they are: call ``mj_kinematics`` (or
    ``mj_forward``/``mj_step``) after changing ``qpos``.
    """
    sid = site_id(model, site)
    pose = np.eye(4)
    pose[:3, :3] = np.asarray(data.site_xmat[sid], dtype=np.float64).reshape(3, 3)
    pose[:3, 3] = data.site_xpos[sid]
    return pose


def flange_poses(model: mujoco.MjModel, q: np.ndarray, site: str = FLANGE_SITE) -> np.ndarray:
    """Forward kinematics by MuJoCo for many joint vectors: ``q`` (N, 6) → poses (N, 4, 4).

    Uses a private ``MjData`` (the caller's state is untouched); other joints of a
    larger scene stay at ``qpos0``.
    """
    mujoco = import_mujoco()
    q = np.asarray(q, dtype=np.float64)
    single = q.ndim == 1
    q = np.atleast_2d(q)
    if q.ndim != 2 or q.shape[1] != len(ARM_JOINTS):
        raise PercussionGymError(f"joint vectors must have shape (N, 6), got {q.shape}")
    data = mujoco.MjData(model)
    qadr = qpos_indices(model)
    sid = site_id(model, site)
    poses = np.zeros((q.shape[0], 4, 4))
    poses[:, 3, 3] = 1.0
    for i, qi in enumerate(q):
        data.qpos[qadr] = qi
        mujoco.mj_kinematics(model, data)
        poses[i, :3, :3] = data.site_xmat[sid].reshape(3, 3)
        poses[i, :3, 3] = data.site_xpos[sid]
    return poses[0] if single else poses
