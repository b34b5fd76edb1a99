"""Where the zero action's gap comes from (docs/results/reach.md): the sound of one
performance along each stage of the chain on env v7 or v8, every row heard against the
env's target.

Rows, per seed state (the seeds' chaos is in every row):

1. **target motion again**: the free caxixi along the target's own motion (the ceiling,
   measured the same way as the other rows);
2. **robot GP**: the free caxixi along the robot's GP of the recording (what the
   inducing values say);
3. **commanded joints**: the free caxixi along the forward kinematics of the joints the
   env commands after IK and the limit QP (the zero action's program);
4. **played motion**: the free caxixi along the pose the simulated UR3's flange really
   gave the caxixi (tracking included);
5. **robot**: the UR3 itself, the zero action in the env (``--version``: 7, the PD servo;
   8, with the torque feedforward).

Rows 1-4 differ only in the motion; 4 and 5 share the motion and differ only in what holds
the caxixi (the target's soft weld to a mocap body against the robot's rigid flange). Each
row gives the window and clip similarity with 95 % bootstrap intervals over the states, and
the RMS and peak distance of its motion from the target's (mm, mrad). All rows are scored
on the whole clip's audio cut at the window edges, the env's own per-window figures beside.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/experiments/reach/gap_split.py \\
        --performances builtin:samba/1000 builtin:tilt/1000 --states 8 --version 7 --json-out runs/gap_split.jsonl
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from scripts.experiments.reach.zero_action import mean_ci

ROWS = ("target motion again", "robot GP", "commanded joints", "played motion", "robot")


def _slerp_poses(t_query: np.ndarray, t: np.ndarray, pos: np.ndarray, quat_wxyz: np.ndarray) -> np.ndarray:
    """Poses (N, 7) [x y z qw qx qy qz] at ``t_query``: positions linear, rotations slerped."""
    from scipy.spatial.transform import Rotation, Slerp

    t_query = np.clip(t_query, t[0], t[-1])
    rotations = Rotation.from_quat(np.column_stack([quat_wxyz[:, 1:], quat_wxyz[:, 0]]))
    xyzw = Slerp(t, rotations)(t_query).as_quat()
    position = np.column_stack([np.interp(t_query, t, pos[:, k]) for k in range(3)])
    return np.column_stack([position, xyzw[:, 3], xyzw[:, :3]])


def pose_distance(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """RMS and peak distance of poses ``a`` from ``b`` (N, 7): position mm, angle mrad."""
    from scipy.spatial.transform import Rotation

    d_mm = 1e3 * np.linalg.norm(a[:, :3] - b[:, :3], axis=1)
    ra = Rotation.from_quat(np.column_stack([a[:, 4:], a[:, 3]]))
    rb = Rotation.from_quat(np.column_stack([b[:, 4:], b[:, 3]]))
    d_mrad = 1e3 * (ra.inv() * rb).magnitude()
    return {"rms_mm": float(np.sqrt(np.mean(d_mm**2))), "peak_mm": float(d_mm.max()),
            "rms_mrad": float(np.sqrt(np.mean(d_mrad**2))), "peak_mrad": float(d_mrad.max())}


def commanded_poses(model, t_s: np.ndarray, t_q: np.ndarray, q_rad: np.ndarray) -> np.ndarray:
    """Poses (N, 7) [x y z qw qx qy qz] of the caxixi's frame at times ``t_s`` for the joints
    ``q_rad`` commanded at ``t_q`` (a cubic spline between them) on the seated robot
    ``model``: forward kinematics, no dynamics. (Linear joints would put a corner at every
    sample, which kicks the free caxixi's weld.)"""
    import mujoco
    from scipy.interpolate import CubicSpline

    from percussion_gym.sim.scene import BASKET_BODY
    from percussion_gym.sim.ur3_model import qpos_indices

    q_at = CubicSpline(t_q, q_rad, axis=0)(np.clip(t_s, t_q[0], t_q[-1]))
    data = mujoco.MjData(model)
    joints = qpos_indices(model)
    body = model.body(BASKET_BODY).id
    poses = np.empty((t_s.size, 7))
    for k, q in enumerate(q_at):
        data.qpos[joints] = q
        mujoco.mj_kinematics(model, data)
        poses[k, :3], poses[k, 3:] = data.xpos[body], data.xquat[body]
    return poses


def scores(target, audio: np.ndarray) -> tuple[float, float]:
    """(mean window similarity, clip similarity) of a whole clip's audio (from t = 0)."""
    windows = [target.score_window(i, audio, offset_s=0.0)[0] for i in range(target.n_windows)]
    return float(np.mean(windows)), float(target.score(audio)[0])


def robot_episode(env, state: int) -> dict:
    """The zero action's episode on seed state ``state``: its audio, the env's own window and
    clip similarities, the commanded joints and the caxixi's simulated poses."""
    raw = env.unwrapped
    env.reset(seed=0, options={"seed_state": int(state)})
    sim = raw._performance.sim
    records, run_window = [], sim.run_window

    def recording_run_window(*args, **kwargs):
        records.append(run_window(*args, **kwargs))
        return records[-1]

    sim.run_window = recording_run_window
    done, windows, audio = False, [], []
    while not done:
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
        done = terminated or truncated
        windows.append(info["similarity"])
        audio.append(raw.last_audio)
    perf = raw._performance
    played = np.all(np.isfinite(perf.q_played), axis=1)
    return {"audio": np.concatenate(audio), "env_window": float(np.mean(windows)), "env_clip": float(info["clip_similarity"]),
            "t_q": perf.t[played], "q": perf.q_played[played],
            "t_sim": np.concatenate([r.t_s for r in records]),
            "pos_sim": np.concatenate([r.basket_pos_m for r in records]),
            "quat_sim": np.concatenate([r.basket_quat_wxyz for r in records])}


def split(spec: str, n_states: int, seed: int, target_seed: int, version: int = 7) -> dict:
    import gymnasium as gym

    from percussion_gym.audio.render import render_poses, target_poses
    from percussion_gym.envs import versioned_id
    from percussion_gym.envs.seed_states import evaluation_states
    from percussion_gym.sim.scene import target_scene

    clock = time.perf_counter()
    env = gym.make(versioned_id("CaxixiRefine", version), demo=spec, seed_states="test", target_seed=target_seed,
                   disable_env_checker=True)
    raw = env.unwrapped
    context = raw.context
    target = context.target
    t, goal = target_poses(context.demo, fit=raw.config.target_fit())
    position, rotation = context.gp.predict(t)
    xyzw = rotation.as_quat()
    gp_poses = np.column_stack([position, xyzw[:, 3], xyzw[:, :3]])
    free = target_scene(n_seeds=context.n_seeds)
    values = {row: {"window": [], "clip": []} for row in ROWS}
    distances = {row: [] for row in ROWS}
    env_window, env_clip = [], []
    for state in evaluation_states(n_states, seed, "test"):
        episode = robot_episode(env, state)
        env_window.append(episode["env_window"])
        env_clip.append(episode["env_clip"])
        motions = {
            "target motion again": goal,
            "robot GP": gp_poses,
            "commanded joints": commanded_poses(raw.model, t, episode["t_q"], episode["q"]),
            "played motion": _slerp_poses(t, episode["t_sim"], episode["pos_sim"], episode["quat_sim"]),
        }
        for row, poses in motions.items():
            render = render_poses(t, poses, np.random.default_rng([int(state), 0x6A9]), n_seeds=context.n_seeds,
                                  sound=target.sound, model=free)
            w, c = scores(target, render.audio) if not render.unstable else (0.0, 0.0)
            values[row]["window"].append(w)
            values[row]["clip"].append(c)
            distances[row].append(pose_distance(poses, goal))
        w, c = scores(target, episode["audio"])
        values["robot"]["window"].append(w)
        values["robot"]["clip"].append(c)
        distances["robot"].append(distances["played motion"][-1])
    env.close()
    rng = np.random.default_rng(seed)
    rows = {}
    for row in ROWS:
        w, w_ci = mean_ci(values[row]["window"], rng)
        c, c_ci = mean_ci(values[row]["clip"], rng)
        rows[row] = {"window": w, "window_ci95": w_ci, "clip": c, "clip_ci95": c_ci,
                     **{k: float(np.mean([d[k] for d in distances[row]])) for k in distances[row][0]}}
    ew, ew_ci = mean_ci(env_window, rng)
    ec, ec_ci = mean_ci(env_clip, rng)
    return {"performance": spec, "version": version, "states": n_states, "target_seed": target_seed, "rows": rows,
            "env_zero_action": {"window": ew, "window_ci95": ew_ci, "clip": ec, "clip_ci95": ec_ci},
            "ceiling": {"window": float(np.mean([w.ceiling_similarity for w in target.windows])),
                        "clip": float(target.ceiling_similarity)},
            "wall_time_s": time.perf_counter() - clock}


def markdown(result: dict) -> str:
    lines = [f"**{result['performance']}**, v{result['version']} ({result['states']} test states; "
             f"the target's own ceiling: window "
             f"{result['ceiling']['window']:.3f}, clip {result['ceiling']['clip']:.3f}; the env's zero action: window "
             f"{result['env_zero_action']['window']:.3f}, clip {result['env_zero_action']['clip']:.3f})", "",
             "| sound | window similarity [95 % CI] | clip similarity [95 % CI] | "
             "motion from the target's: RMS mm / mrad | peak mm / mrad |",
             "|---|---|---|---|---|"]
    for name, r in result["rows"].items():
        lines.append(f"| {name} | {r['window']:.3f} [{r['window_ci95'][0]:.3f}, {r['window_ci95'][1]:.3f}] | "
                     f"{r['clip']:.3f} [{r['clip_ci95'][0]:.3f}, {r['clip_ci95'][1]:.3f}] | "
                     f"{r['rms_mm']:.2f} / {r['rms_mrad']:.1f} | {r['peak_mm']:.1f} / {r['peak_mrad']:.0f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--performances", nargs="*", default=["builtin:samba/1000", "builtin:tilt/1000"])
    parser.add_argument("--states", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--target-seed", type=int, default=0)
    parser.add_argument("--version", type=int, default=7, help="the env version whose robot plays (7 or 8)")
    parser.add_argument("--json-out", default=None, help="append one JSON line per performance to this file")
    args = parser.parse_args()
    for spec in args.performances:
        result = split(spec, args.states, args.seed, args.target_seed, args.version)
        print(markdown(result), flush=True)
        if args.json_out:
            with open(args.json_out, "a") as handle:
                handle.write(json.dumps(result) + "\n")


if __name__ == "__main__":
    main()
