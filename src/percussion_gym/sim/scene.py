"""MuJoCo scenes with the caxixi: on the UR3 flange, or free-flying along a pose trajectory.

Both are composed with ``mujoco.MjSpec`` from ``assets/ur3_mjcf/caxixi.xml`` (the basket
body ``basket`` and a template body ``seed``):

Names get the prefix ``caxixi_`` (body ``caxixi_basket``, site ``caxixi_instrument``,
geoms ``caxixi_wall00``..., ``caxixi_bottom``, ``caxixi_top``, ``caxixi_handle``).

* :func:`robot_scene`: ``ur3.xml`` with the basket attached to body ``tool`` through the
  flange → instrument transform of :func:`percussion_gym.robot.retarget.default_tool`
  (handle gripped 0.12 m up the axis), ``gravcomp=1`` (the controller knows the payload).
* :func:`target_scene`: the basket on a free joint, pulled by a stiff weld equality to a
  mocap body ``caxixi_target`` (the pose reference). The basket is a real dynamic body:
  its walls hit the seeds with the velocities the weld gives it (nothing is teleported),
  and seed impacts push it back a little. ``gravcomp=1`` (the hand carries it).

Seeds are bodies ``seed00``, ``seed01``, ... in the worldbody (MuJoCo allows no free
joint under the flange), copies of the template's sphere, each with three slide joints
(default, ``seed_joint="slide"``: translation only, cheaper) or a free joint. They collide with the
basket only; seed–seed collisions are off unless ``seed_collisions=True`` (or
:func:`set_seed_collisions` on a compiled model).

Recording sensors (world frame) are added for the runner: ``rec_seedNN_pos`` /
``rec_seedNN_vel`` (framepos / framelinvel of each seed) and ``rec_caxixi_pos`` /
``_quat`` / ``_linvel`` / ``_angvel`` of site ``caxixi_instrument`` (the instrument frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from percussion_gym.assets import asset_path
from percussion_gym.errors import PercussionGymError
from percussion_gym.sim.events import BOTTOM, SEED, TOP, WALL
from percussion_gym.sim.rollout import rollout_steps
from percussion_gym.sim.ur3_model import import_mujoco

CAXIXI_XML = "caxixi.xml"
PREFIX = "caxixi_"
BASKET_BODY = "caxixi_basket"
BASKET_SITE = "caxixi_instrument"
TARGET_BODY = "caxixi_target"
WELD_NAME = "caxixi_weld"
DEFAULT_N_SEEDS = 6
DEFAULT_TIMESTEP_S = 0.0005
# weld basket <- mocap: time constant and damping ratio (MuJoCo solref). It lags a
# moving target by about 2 * timeconst * dampratio**2 * velocity; the runner leads the
# mocap reference by that time to compensate.
WELD_TIMECONST_S = 0.002
WELD_DAMPRATIO = 1.0
SEED_CONTYPE = 4
BASKET_BIT = 2
SEED_SEED_BIT = 4
SOLVER_ITERATIONS = 20
SOLVER_LS_ITERATIONS = 10


@dataclass(frozen=True)
class SceneInfo:
    """Indices and geometry of a composed scene (read back from the model by name)."""

    kind: str  # "robot" or "target"
    n_seeds: int
    seed_body: np.ndarray  # (S,) body ids
    seed_geom: np.ndarray  # (S,) geom ids
    seed_free: bool  # free joints (pos 3 + quat 4 / linvel 3 + angvel 3) or 3 slide joints (pos 3 / vel 3)
    seed_qpos: np.ndarray  # (S,) qpos address of each seed's position (world, m)
    seed_dof: np.ndarray  # (S,) dof address of each seed's linear velocity (world, m/s)
    seed_radius_m: float
    basket_body: int
    basket_site: int
    basket_qpos: int  # target scene: qpos address of the basket's free joint, else -1
    basket_dof: int  # target scene: dof address, else -1
    mocap: int  # target scene: mocap index of caxixi_target, else -1
    geom_surface: np.ndarray  # (ngeom,) events.WALL/BOTTOM/TOP for basket geoms, SEED for seeds, -1 else
    inner_radius_top_m: float  # inner wall radius at the top (narrowest)
    inner_radius_bottom_m: float
    floor_z_m: float  # upper face of the bottom disc, instrument frame
    ceiling_z_m: float  # lower face of the top cap, instrument frame
    bound_radius_m: float  # bounding cylinder of the basket (outer), instrument frame
    bound_z_m: tuple[float, float]
    sensor_seed_pos: np.ndarray  # (S, 3) sensordata columns
    sensor_seed_vel: np.ndarray  # (S, 3)
    sensor_basket_pos: np.ndarray  # (3,)
    sensor_basket_quat: np.ndarray  # (4,) w x y z
    sensor_basket_linvel: np.ndarray  # (3,)
    sensor_basket_angvel: np.ndarray  # (3,)


def _caxixi_spec():
    mujoco = import_mujoco()
    return mujoco.MjSpec.from_file(str(asset_path("ur3_mjcf", CAXIXI_XML)))


SEED_JOINTS = ("free", "slide")
# "slide" (3 translational DoF per seed) runs about 1.6x faster than "free" (6 DoF): with
# 10 seeds the robot scene reaches ~14x real time instead of ~9x. Seeds then slide (with
# friction) instead of rolling; impacts, which make the sound, are the same kind.
DEFAULT_SEED_JOINT = "slide"


def _add_seeds(spec, template_geom, n_seeds: int, seed_collisions: bool, seed_joint: str = "free") -> None:
    mujoco = import_mujoco()
    if seed_joint not in SEED_JOINTS:
        raise PercussionGymError(f"seed_joint must be one of {SEED_JOINTS}, got {seed_joint!r}")
    for i in range(n_seeds):
        if seed_joint == "free":
            body = spec.worldbody.add_body(name=f"seed{i:02d}", pos=[0.0, 0.0, -1.0 - 0.01 * i])
            body.add_freejoint(name=f"seed{i:02d}")
        else:  # translation only (3 DoF): a sliding point mass, cheaper; qpos = world position
            body = spec.worldbody.add_body(name=f"seed{i:02d}")
            for axis, suffix in (((1, 0, 0), ""), ((0, 1, 0), "_y"), ((0, 0, 1), "_z")):
                body.add_joint(name=f"seed{i:02d}{suffix}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=list(axis))
        geom = body.add_geom(name=f"seed{i:02d}")
        for attr in ("type", "size", "mass", "condim", "friction", "solref", "solimp", "solmix", "priority", "rgba",
                     "margin", "gap"):
            setattr(geom, attr, getattr(template_geom, attr))
        geom.contype = SEED_CONTYPE
        geom.conaffinity = BASKET_BIT | (SEED_SEED_BIT if seed_collisions else 0)
        for kind, suffix in (
            (mujoco.mjtSensor.mjSENS_FRAMEPOS, "pos"),
            (mujoco.mjtSensor.mjSENS_FRAMELINVEL, "vel"),
        ):
            spec.add_sensor(name=f"rec_seed{i:02d}_{suffix}", type=kind, objtype=mujoco.mjtObj.mjOBJ_BODY, objname=f"seed{i:02d}")


def _add_basket_sensors(spec) -> None:
    mujoco = import_mujoco()
    for kind, suffix in (
        (mujoco.mjtSensor.mjSENS_FRAMEPOS, "pos"),
        (mujoco.mjtSensor.mjSENS_FRAMEQUAT, "quat"),
        (mujoco.mjtSensor.mjSENS_FRAMELINVEL, "linvel"),
        (mujoco.mjtSensor.mjSENS_FRAMEANGVEL, "angvel"),
    ):
        spec.add_sensor(name=f"rec_caxixi_{suffix}", type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=BASKET_SITE)


def _options(spec, timestep_s: float) -> None:
    mujoco = import_mujoco()
    if not (math.isfinite(timestep_s) and 0 < timestep_s <= 0.001):
        raise PercussionGymError(f"timestep_s must be in (0, 1 ms] for mm-sized seeds, got {timestep_s!r}")
    spec.option.timestep = float(timestep_s)
    spec.option.iterations = SOLVER_ITERATIONS
    spec.option.ls_iterations = SOLVER_LS_ITERATIONS
    spec.option.noslip_iterations = 0
    spec.option.solver = mujoco.mjtSolver.mjSOL_NEWTON  # CG with few iterations let seeds through the wall
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL  # elliptic cones lost seeds with these soft contacts
    # the seeds' contacts touch few dofs: sparse Jacobians made the robot scene with 10
    # seeds 1.3x faster (6.3x -> 8.2x real time on samba's reproduction, same results)
    spec.option.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE
    # the basket's BVH has only ~23 geoms: its midphase costs more than it saves
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)


def _compose(parent, n_seeds: int, seed_collisions: bool, timestep_s: float, attach_frame, seed_joint: str = "free"):
    """Attach the caxixi basket into ``attach_frame`` of ``parent`` and add seeds."""
    if int(n_seeds) != n_seeds or n_seeds < 0 or n_seeds > 99:
        raise PercussionGymError(f"n_seeds must be an integer in 0..99, got {n_seeds!r}")
    caxixi = _caxixi_spec()
    caxixi.option.timestep = float(timestep_s)  # no attach conflict with the parent's option
    template_geom = caxixi.geom("seed")
    _options(parent, timestep_s)
    basket = attach_frame.attach_body(caxixi.body("basket"), PREFIX, "")
    basket.gravcomp = 1.0
    _add_seeds(parent, template_geom, int(n_seeds), seed_collisions, seed_joint)
    _add_basket_sensors(parent)
    return basket


def robot_scene(
    n_seeds: int = DEFAULT_N_SEEDS,
    seed_collisions: bool = False,
    timestep_s: float = DEFAULT_TIMESTEP_S,
    handle_m: float | None = None,
    seed_joint: str = DEFAULT_SEED_JOINT,
    tool=None,
    feedforward: bool = False,
):
    """UR3 + caxixi on the flange, ``n_seeds`` seeds (parked away until
    :func:`initial_seed_state` places them). ``seed_joint``: ``"slide"`` (default: three
    slide joints, no rotation, about 1.6x faster) or ``"free"`` (a free joint). ``tool``:
    the flange → instrument transform (4, 4) the caxixi is mounted by
    (:class:`percussion_gym.reproduction.placement.Mounting`'s ``tool``; default the
    handle ``handle_m`` up the flange's axis). ``feedforward``: six more actuators, torque
    motors the runner fills with the reference's inverse dynamics
    (:mod:`percussion_gym.sim.feedforward`; off by default). Returns a compiled ``MjModel``."""
    mujoco = import_mujoco()
    from scipy.spatial.transform import Rotation

    from percussion_gym.robot.retarget import DEFAULT_HANDLE_M, default_tool

    spec = mujoco.MjSpec.from_file(str(asset_path("ur3_mjcf", "ur3.xml")))
    if tool is None:
        tool = default_tool(DEFAULT_HANDLE_M if handle_m is None else handle_m)
    elif handle_m is not None:
        raise ValueError("give handle_m or tool, not both")
    tool = np.asarray(tool, dtype=np.float64)
    xyzw = Rotation.from_matrix(tool[:3, :3]).as_quat()
    frame = spec.body("tool").add_frame(pos=tool[:3, 3].tolist(), quat=[xyzw[3], xyzw[0], xyzw[1], xyzw[2]])
    _compose(spec, n_seeds, seed_collisions, timestep_s, frame, seed_joint)
    if feedforward:
        from percussion_gym.sim.feedforward import add_feedforward_actuators

        add_feedforward_actuators(spec)
    _add_view(spec)
    return _compile(spec)


def seat_robot(model, world_from_base=None) -> None:
    """Put the robot scene's UR3 base at ``world_from_base`` (4, 4; None: the world origin,
    as compiled), in place. The refinement env (v7) seats the robot so that the world is
    the performer's frame: the caxixi then moves through the world exactly as the target's
    free caxixi does. MuJoCo's pyramidal friction cones are not invariant under a turn about
    the vertical (a 136° turn of samba's motion gave 37 % more seed impacts; a quarter turn
    none), so a placement's yaw must not turn the simulated world."""
    from scipy.spatial.transform import Rotation

    base = model.body("base").id
    if world_from_base is None:
        model.body_pos[base] = 0.0
        model.body_quat[base] = (1.0, 0.0, 0.0, 0.0)
        return
    transform = np.asarray(world_from_base, dtype=np.float64)
    xyzw = Rotation.from_matrix(transform[:3, :3]).as_quat()
    model.body_pos[base] = transform[:3, 3]
    model.body_quat[base] = (xyzw[3], xyzw[0], xyzw[1], xyzw[2])


def _add_view(spec) -> None:
    """Lights and the ``front`` camera of scene.xml, for off-screen rendering only
    (no physical effect)."""
    spec.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.worldbody.add_light(name="key", pos=[0.6, -0.8, 2.2], dir=[-0.25, 0.35, -1.0])
    spec.worldbody.add_camera(name="front", pos=[1.1, -0.75, 0.7], xyaxes=[0.6078, 0.7941, 0, -0.2982, 0.2282, 0.9268], fovy=55)


def target_scene(n_seeds: int = DEFAULT_N_SEEDS, seed_collisions: bool = False, timestep_s: float = DEFAULT_TIMESTEP_S,
                 seed_joint: str = DEFAULT_SEED_JOINT):
    """Free caxixi welded to the mocap body ``caxixi_target``, ``n_seeds`` seeds
    (``seed_joint`` as in :func:`robot_scene`). Returns a compiled ``MjModel``."""
    mujoco = import_mujoco()
    spec = mujoco.MjSpec()
    spec.modelname = "caxixi target"
    spec.compiler.autolimits = True
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    frame = spec.worldbody.add_frame()
    basket = _compose(spec, n_seeds, seed_collisions, timestep_s, frame, seed_joint)
    basket.add_freejoint(name="caxixi_free")
    spec.worldbody.add_body(name=TARGET_BODY, mocap=True)
    eq = spec.add_equality(name=WELD_NAME, type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                           name1=TARGET_BODY, name2=BASKET_BODY)
    data = np.zeros(12)
    data[6] = 1.0  # relative pose: identity
    data[10] = 1.0  # torquescale
    eq.data = data
    eq.solref = [WELD_TIMECONST_S, WELD_DAMPRATIO]
    eq.solimp = [0.99, 0.99, 0.001, 0.5, 2.0]
    return _compile(spec)


def weld_lead_s() -> float:
    """How far ahead the mocap reference is played to cancel the weld's velocity lag."""
    return 2.0 * WELD_TIMECONST_S * WELD_DAMPRATIO**2


def _compile(spec):
    try:
        return spec.compile()
    except ValueError as exc:
        raise PercussionGymError(f"cannot compile the caxixi scene: {exc}") from exc


def set_seed_collisions(model, enabled: bool) -> None:
    """Switch seed–seed collisions on or off on a compiled model (in place)."""
    info = scene_info(model)
    for gid in info.seed_geom:
        if enabled:
            model.geom_conaffinity[gid] |= SEED_SEED_BIT
        else:
            model.geom_conaffinity[gid] &= ~SEED_SEED_BIT
    refresh_collision_bits(model, info.seed_body)


def refresh_collision_bits(model, bodies=None) -> None:
    """Recompute the per-body OR of the geoms' contype/conaffinity that MuJoCo's broad phase
    reads (after a geom's bits changed on a compiled model); ``bodies``: default all."""
    for bid in range(model.nbody) if bodies is None else bodies:
        geoms = range(model.body_geomadr[bid], model.body_geomadr[bid] + model.body_geomnum[bid])
        model.body_contype[bid] = np.bitwise_or.reduce([int(model.geom_contype[g]) for g in geoms] or [0])
        model.body_conaffinity[bid] = np.bitwise_or.reduce([int(model.geom_conaffinity[g]) for g in geoms] or [0])


def seed_collisions_enabled(model) -> bool:
    info = scene_info(model)
    return bool(info.n_seeds) and bool(np.all(model.geom_conaffinity[info.seed_geom] & SEED_SEED_BIT))


def _id(model, objtype, name: str) -> int:
    mujoco = import_mujoco()
    i = mujoco.mj_name2id(model, objtype, name)
    if i < 0:
        raise PercussionGymError(f"the model is not a caxixi scene: no {objtype.name[6:].lower()} named {name!r}")
    return int(i)


def _sensor_cols(model, name: str) -> np.ndarray:
    mujoco = import_mujoco()
    sid = _id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
    adr = int(model.sensor_adr[sid])
    return np.arange(adr, adr + int(model.sensor_dim[sid]), dtype=np.intp)


def scene_info(model) -> SceneInfo:
    """Read the seeds, basket and recording sensors of a model made here."""
    mujoco = import_mujoco()
    obj = mujoco.mjtObj
    n = 0
    while mujoco.mj_name2id(model, obj.mjOBJ_BODY, f"seed{n:02d}") >= 0:
        n += 1
    seed_body = np.array([_id(model, obj.mjOBJ_BODY, f"seed{i:02d}") for i in range(n)], dtype=np.intp)
    seed_geom = np.array([_id(model, obj.mjOBJ_GEOM, f"seed{i:02d}") for i in range(n)], dtype=np.intp)
    seed_joint = np.array([_id(model, obj.mjOBJ_JOINT, f"seed{i:02d}") for i in range(n)], dtype=np.intp)
    basket_body = _id(model, obj.mjOBJ_BODY, BASKET_BODY)
    kind = "robot" if mujoco.mj_name2id(model, obj.mjOBJ_JOINT, "shoulder_pan_joint") >= 0 else "target"
    basket_qpos = basket_dof = mocap = -1
    if kind == "target":
        jid = _id(model, obj.mjOBJ_JOINT, "caxixi_free")
        basket_qpos, basket_dof = int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])
        mocap = int(model.body_mocapid[_id(model, obj.mjOBJ_BODY, TARGET_BODY)])
    surface = np.full(model.ngeom, -1, dtype=np.int64)
    surface[seed_geom] = SEED
    wall_ids = []
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, obj.mjOBJ_GEOM, g) or ""
        if int(model.geom_bodyid[g]) != basket_body:
            continue
        if name.startswith(PREFIX + "wall"):
            surface[g] = WALL
            wall_ids.append(g)
        elif name == PREFIX + "bottom":
            surface[g] = BOTTOM
        elif name == PREFIX + "top":
            surface[g] = TOP
    bottom = _id(model, obj.mjOBJ_GEOM, PREFIX + "bottom")
    top = _id(model, obj.mjOBJ_GEOM, PREFIX + "top")
    # geom_pos of basket geoms is relative to the basket body == instrument frame
    # (the attachment frame only places the body).
    wall_half_thick = float(model.geom_size[wall_ids[0], 0]) if wall_ids else 0.0
    wall_r = np.array([np.hypot(*model.geom_pos[g, :2]) for g in wall_ids]) if wall_ids else np.zeros(1)
    r_top = float(model.geom_size[top, 0]) - wall_half_thick
    r_mid = float(wall_r.mean()) - wall_half_thick
    floor_z = float(model.geom_pos[bottom, 2] + model.geom_size[bottom, 1])
    ceiling_z = float(model.geom_pos[top, 2] - model.geom_size[top, 1])
    return SceneInfo(
        kind=kind,
        n_seeds=n,
        seed_body=seed_body,
        seed_geom=seed_geom,
        seed_free=bool(n == 0 or model.jnt_type[seed_joint[0]] == mujoco.mjtJoint.mjJNT_FREE),
        seed_qpos=model.jnt_qposadr[seed_joint].astype(np.intp),
        seed_dof=model.jnt_dofadr[seed_joint].astype(np.intp),
        seed_radius_m=float(model.geom_size[seed_geom[0], 0]) if n else 0.0,
        basket_body=basket_body,
        basket_site=_id(model, obj.mjOBJ_SITE, BASKET_SITE),
        basket_qpos=basket_qpos,
        basket_dof=basket_dof,
        mocap=mocap,
        geom_surface=surface,
        inner_radius_top_m=r_top,
        inner_radius_bottom_m=2 * r_mid - r_top,
        floor_z_m=floor_z,
        ceiling_z_m=ceiling_z,
        bound_radius_m=float(model.geom_size[bottom, 0]),
        bound_z_m=(float(model.geom_pos[bottom, 2] - model.geom_size[bottom, 1]),
                   float(model.geom_pos[top, 2] + model.geom_size[top, 1])),
        sensor_seed_pos=np.array([_sensor_cols(model, f"rec_seed{i:02d}_pos") for i in range(n)], dtype=np.intp).reshape(n, 3),
        sensor_seed_vel=np.array([_sensor_cols(model, f"rec_seed{i:02d}_vel") for i in range(n)], dtype=np.intp).reshape(n, 3),
        sensor_basket_pos=_sensor_cols(model, "rec_caxixi_pos"),
        sensor_basket_quat=_sensor_cols(model, "rec_caxixi_quat"),
        sensor_basket_linvel=_sensor_cols(model, "rec_caxixi_linvel"),
        sensor_basket_angvel=_sensor_cols(model, "rec_caxixi_angvel"),
    )


@dataclass(frozen=True)
class SettledState:
    """Full-physics state (``mjSTATE_FULLPHYSICS``, time reset to 0) and the solver warm start."""

    state: np.ndarray
    warmstart: np.ndarray

    def __iter__(self):
        return iter((self.state, self.warmstart))


def _pose_pos_quat(start_pose) -> tuple[np.ndarray, np.ndarray]:
    if start_pose is None:
        return np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    p = np.asarray(start_pose, dtype=np.float64)
    if p.shape == (4, 4):
        from scipy.spatial.transform import Rotation

        xyzw = Rotation.from_matrix(p[:3, :3]).as_quat()
        return p[:3, 3].copy(), np.array([xyzw[3], *xyzw[:3]])
    if p.shape == (7,):
        return p[:3].copy(), p[3:] / np.linalg.norm(p[3:])
    raise PercussionGymError(f"start_pose must be 4×4 or [x y z qw qx qy qz], got shape {p.shape}")


def sample_seed_positions(info: SceneInfo, rng: np.random.Generator, clearance_m: float = 0.001, fill: float = 0.5,
                          max_tries: int = 100000) -> np.ndarray:
    """Random, non-overlapping seed centres (S, 3) in the instrument frame, inside the
    basket's inner cylinder (radius of the narrow top, lower ``fill`` of the height), by
    rejection sampling."""
    rs = info.seed_radius_m
    r_max = info.inner_radius_top_m - rs - clearance_m
    z_lo = info.floor_z_m + rs + clearance_m
    z_hi = z_lo + fill * (info.ceiling_z_m - rs - clearance_m - z_lo)
    out = np.zeros((info.n_seeds, 3))
    placed, tries = 0, 0
    while placed < info.n_seeds:
        tries += 1
        if tries > max_tries:
            raise PercussionGymError(f"cannot place {info.n_seeds} seeds in the basket without overlap")
        r = r_max * math.sqrt(rng.random())
        phi = 2 * math.pi * rng.random()
        p = np.array([r * math.cos(phi), r * math.sin(phi), z_lo + (z_hi - z_lo) * rng.random()])
        if placed and np.min(np.linalg.norm(out[:placed] - p, axis=1)) < 2 * rs + clearance_m:
            continue
        out[placed] = p
        placed += 1
    return out


def initial_seed_state(model, rng: np.random.Generator, *, start_q=None, start_pose=None, settle_s: float = 0.3,
                       data=None) -> SettledState:
    """Seeds placed at random inside the basket (``rng``: a numpy Generator) and
    settled for ``settle_s`` of simulation with the basket at rest: robot scene at
    joint angles ``start_q`` (default the ``home`` keyframe, servos holding it), target
    scene at ``start_pose`` (4×4 or [x y z qw qx qy qz], default the origin; mocap and
    basket there). Deterministic for a given generator state. The returned state's
    time is 0. ``data`` (optional) is used as scratch and left at the settled state."""
    mujoco = import_mujoco()

    info = scene_info(model)
    if data is None:
        data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)
    S = mujoco.mjtState
    if info.kind == "robot":
        from percussion_gym.sim.ur3_model import (
            position_actuator_ids,
            qpos_indices,
            velocity_actuator_ids,
        )

        qadr = qpos_indices(model)
        if start_q is None:
            kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
            start_q = model.key_qpos[kid, qadr] if kid >= 0 else np.zeros(6)
        q0 = np.asarray(start_q, dtype=np.float64)
        if q0.shape != (6,) or not np.all(np.isfinite(q0)):
            raise PercussionGymError(f"start_q must be 6 finite joint angles, got {start_q!r}")
        data.qpos[qadr] = q0
        control = np.zeros(model.nu)
        control[position_actuator_ids(model)] = q0
        control[velocity_actuator_ids(model)] = 0.0
        control_spec = S.mjSTATE_CTRL
    else:
        pos, quat = _pose_pos_quat(start_pose)
        data.qpos[info.basket_qpos : info.basket_qpos + 3] = pos
        data.qpos[info.basket_qpos + 3 : info.basket_qpos + 7] = quat
        data.mocap_pos[info.mocap] = pos
        data.mocap_quat[info.mocap] = quat
        control = np.concatenate([pos, quat])
        control_spec = S.mjSTATE_MOCAP_POS | S.mjSTATE_MOCAP_QUAT
    mujoco.mj_kinematics(model, data)
    origin = data.site_xpos[info.basket_site].copy()
    rot = data.site_xmat[info.basket_site].reshape(3, 3).copy()
    local = sample_seed_positions(info, rng)
    for i, p in enumerate(local):
        a = info.seed_qpos[i]
        data.qpos[a : a + 3] = origin + rot @ p
        if info.seed_free:
            data.qpos[a + 3 : a + 7] = [1.0, 0.0, 0.0, 0.0]
    state = np.empty(mujoco.mj_stateSize(model, S.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state, S.mjSTATE_FULLPHYSICS)
    warm = np.zeros(model.nv)
    n = round(settle_s / model.opt.timestep)
    if n > 0:
        states, _, warm = rollout_steps(model, data, state, np.tile(control, (n, 1)), control_spec, warm)
        state = states[-1].copy()
    state[0] = 0.0
    mujoco.mj_setState(model, data, state, S.mjSTATE_FULLPHYSICS)
    return SettledState(state, warm)
