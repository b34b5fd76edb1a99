"""Compare the limit-handling methods on the built-ins and write docs/results/limits.md.

For each built-in: the IK solution of the GP trajectory (default placement), then
the paper's chain (moving average + removal of speed-violating waypoints), our
timing-preserving QP, and uniform time scaling — each with the drivers' conservative
5 rad/s² and with the torque-based playing limits measured here. Reported: joint RMS
deviation from the IK solution, instrument deviation (m, rad), max |q̇|/limit, max
|q̈|/limit, how far the beats move, and the MuJoCo tracking error.

Run:  .venv/bin/python scripts/experiments/limits/compare_limits.py
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from percussion_gym.demo.loading import load_demonstration  # noqa: E402
from percussion_gym.demo.synthetic import BUILTIN_STYLES  # noqa: E402
from percussion_gym.reproduction import ReproductionConfig, reproduce, track_reproduction  # noqa: E402
from percussion_gym.robot import ur3  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]


def torque_limited_accelerations(q: np.ndarray) -> np.ndarray:
    """Per pose, (τ_max − |gravity torque|) / M_jj: the acceleration each joint can
    reach alone from rest at that pose in the MuJoCo UR3 (no payload), rad/s²."""
    import mujoco

    from percussion_gym.sim.ur3_model import load_ur3, torque_limits_nm

    model = load_ur3()
    data = mujoco.MjData(model)
    tau = torque_limits_nm(model)
    out = []
    mass = np.zeros((model.nv, model.nv))
    for pose in q:
        data.qpos[:6] = pose
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, mass)
        out.append((tau - np.abs(data.qfrc_bias[:6])) / np.diag(mass)[:6])
    return np.array(out)


def fmt(values) -> str:
    return "[" + ", ".join(f"{v:.0f}" for v in values) + "]"


def acceleration_section() -> list[str]:
    lines = [
        "## Which acceleration limit?",
        "",
        "The UR3's joint acceleration limit is not published; ROS drivers use 5 rad/s² for point-to-point "
        "moves. Torque-limited acceleration of each joint alone from rest, (τ_max − |τ_gravity|) / M_jj in the "
        "MuJoCo UR3, minimum over the poses of each built-in's IK solution, against what the IK solution asks for:",
        "",
        "| built-in | torque-limited min (rad/s²) | IK solution needs, 99th percentile (rad/s²) |",
        "|---|---|---|",
    ]
    for name in BUILTIN_STYLES:
        result = reproduce(load_demonstration(f"builtin:{name}"), ReproductionConfig(limits="timescale"))
        dt = result.t_s[1] - result.t_s[0]
        needed = np.abs(np.gradient(np.gradient(result.q_ik, dt, axis=0), dt, axis=0))
        available = torque_limited_accelerations(result.q_ik[::30]).min(axis=0)
        lines.append(f"| {name} | {fmt(available)} | {fmt(np.percentile(needed, 99, axis=0))} |")
    lines += [
        "",
        f"5 rad/s² is 15–40× below what the motors can do and 10–40× below what the shakes need, so with it "
        f"every method must either flatten the strokes or slow the music down. The default playing limit "
        f"`ur3.PLAYING_ACCEL_LIMIT_RAD_S2` = {fmt(ur3.PLAYING_ACCEL_LIMIT_RAD_S2)} rad/s² is about half the "
        "torque-limited minimum (headroom for the instrument's payload and velocity-dependent torques); "
        "the 5 rad/s² of the drivers stays available (`ReproductionConfig(accel_limit_rad_s2=5.0)`).",
        "",
    ]
    return lines


def comparison_section(track: bool) -> list[str]:
    lines = [
        "## Limit methods on the built-ins",
        "",
        "| built-in | accel limit | method | joint RMS dev (rad) | instrument dev (mm / rad) | max q̇/limit | max q̈/limit | beats moved mean / max (ms) | duration (s) | tracking RMS / max (mrad) |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in BUILTIN_STYLES:
        demo = load_demonstration(f"builtin:{name}")
        for accel_label, accel in (("5 rad/s²", 5.0), ("playing", None)):
            for method in ("paper", "qp", "timescale"):
                config = ReproductionConfig(limits=method)
                if accel is not None:
                    config = replace(config, accel_limit_rad_s2=accel)
                r = reproduce(demo, config)
                if track:
                    track_reproduction(r)
                p = r.report
                tracking = f"{1e3 * p['tracking_rms_rad']:.2f} / {1e3 * p['tracking_max_rad']:.1f}" if track else "-"
                lines.append(
                    f"| {name} | {accel_label} | {method} | {p['joint_rms_deviation_rad']:.4f} | "
                    f"{1e3 * p['instrument_rms_deviation_m']:.1f} / {p['instrument_rms_deviation_rad']:.3f} | "
                    f"{p['max_velocity_ratio']:.2f} | {p['max_acceleration_ratio']:.2f} | "
                    f"{1e3 * p['timing_shift_mean_s']:.0f} / {1e3 * p['timing_shift_max_s']:.0f} | {p['duration_s']:.1f} | {tracking} |"
                )
        print(f"{name} done", flush=True)
    return lines + [""]


def window_section() -> list[str]:
    demo = load_demonstration("builtin:samba")
    lines = [
        "## The paper's moving-average window (builtin:samba, playing limits)",
        "",
        "| window (samples at 300 Hz) | removed waypoints | instrument dev (mm) | max q̇/limit | max q̈/limit |",
        "|---:|---:|---:|---:|---:|",
    ]
    for window in (1, 3, 5, 9, 15, 31):
        p = reproduce(demo, ReproductionConfig(limits="paper", moving_average_window=window)).report
        lines.append(
            f"| {window} | {p['removed_waypoints']} | {1e3 * p['instrument_rms_deviation_m']:.2f} | "
            f"{p['max_velocity_ratio']:.2f} | {p['max_acceleration_ratio']:.2f} |"
        )
    return lines + [
        "",
        "On the GP trajectory (already smooth) the moving average mostly trims acceleration peaks and the "
        "removal step has nothing left to remove at the playing limits. The default window, 15 samples (50 ms), "
        "is the widest that keeps the instrument within 1 mm (the mocap noise) of the IK solution.",
        "",
    ]


def main() -> None:
    start = time.perf_counter()
    out = ROOT / "docs" / "results" / "limits.md"
    lines = [
        "# Joint limits: the paper's filter, our QP, time scaling",
        "",
        "Command: `.venv/bin/python scripts/experiments/limits/compare_limits.py`. UR3 speed limits π rad/s (base, shoulder, elbow) "
        "and 2π rad/s (wrists). Deviations are against the unfiltered IK solution of the GP trajectory; "
        "'beats moved' compares the stroke reversals of the dominant joint; tracking is the MuJoCo UR3 "
        "following the reference.",
        "",
        *acceleration_section(),
        *comparison_section(track=True),
        *window_section(),
        f"Run time {time.perf_counter() - start:.0f} s.",
        "",
    ]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
