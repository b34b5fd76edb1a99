"""refine --robot (agents/refine_by_playing.py) on the twin: the whole loop on a short piece,
a kill in mid-trial resumed, a protective stop, and the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("cma")
pytest.importorskip("mujoco")

from agents import refine_by_playing as module  # noqa: E402
from percussion_gym.cli import main as cli  # noqa: E402
from percussion_gym.demo.readers.native import write_npz  # noqa: E402
from percussion_gym.demo.synthetic import perform  # noqa: E402
from percussion_gym.errors import PercussionGymError  # noqa: E402
from percussion_gym.playing.safety import JointBox  # noqa: E402

SHORT = perform("samba", 0, duration_s=3.0).measured  # 3 windows of 1 s
QUICK = {"n_reference_states": 1, "n_target_renders": 2}
TWIN = "twin:servoj:125:0.1:600"  # the robot's controller: given to the twin only


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    return JointBox((-2 * math.pi,) * 6, (2 * math.pi,) * 6).save(tmp_path_factory.mktemp("box") / "box.json")


def _refine(out, box, **kwargs):
    options = {"trials": 2, "repeats": 2, "joint_box": box, "controller": "servoj:125:0.1:300", "env_overrides": QUICK,
               "say": lambda text: None, **kwargs}
    return module.refine_by_playing(SHORT, out, TWIN, **options)


@pytest.fixture(scope="module")
def refined(tmp_path_factory, box):
    out = tmp_path_factory.mktemp("rbp")
    return out, _refine(out, box)


@pytest.mark.long
def test_the_loop_calibrates_searches_and_compares_paired(refined):
    out, report = refined
    assert [t["trial"] for t in report["curve"]] == [1, 2] and report["plays"] == 1 + 2 + 3 * 2
    assert json.loads((out / "controller_model.json").read_text())["format"] == "percussion_gym.controller/1"
    assert len(report["fits"]) == 3  # the calibration play's log and every trial's refit the model
    comparison = report["comparison"]
    for name in ("recalibrated", "refined"):
        assert comparison[name]["clip"]["gap_closure_ci95"] is not None
    assert report["recommended"] in ("refined", "baseline")
    lower = comparison["refined"]["clip"]["gap_closure_ci95"][0]
    assert (report["recommended"] == "refined") == (lower > 0)
    for name in ("calibration", "trial_000", "trial_001", "compare_refined_1"):
        assert (out / "plays" / name / "log.csv").is_file() and (out / "plays" / name / "take.wav").is_file()
    for name in ("baseline", "recalibrated", "refined"):
        assert (out / "programs" / f"{name}_trajectory.script").is_file()


@pytest.mark.long
def test_a_kill_in_mid_trial_loses_only_that_trial(tmp_path, box, refined, monkeypatch):
    out = tmp_path / "killed"
    real, calls = module.Session.play, []

    def killed_in_the_second_trial(self, program, name, state):
        calls.append(name)
        if name == "trial_001":
            raise KeyboardInterrupt
        return real(self, program, name, state)

    monkeypatch.setattr(module.Session, "play", killed_in_the_second_trial)
    with pytest.raises(KeyboardInterrupt):
        _refine(out, box)
    monkeypatch.setattr(module.Session, "play", real)
    saved = module._load_state(out)
    assert [t["name"] for t in saved["trials"]] == ["trial_000"] and saved["plays"] == 2
    resumed = _refine(out, box, resume=True)
    _, uninterrupted = refined
    assert resumed["curve"] == uninterrupted["curve"]  # the same seeds, programs and search as one run
    assert resumed["comparison"] == uninterrupted["comparison"]
    with pytest.raises(PercussionGymError, match="already holds"):
        _refine(out, box)  # never over a refinement without --resume or --overwrite


def test_a_protective_stop_ends_the_refinement_with_the_recording_kept(tmp_path, box):
    with pytest.raises(PercussionGymError, match="the play stopped: protective stop"):
        _refine(tmp_path / "stop", box, twin_protective_stop_at_s=1.0)
    assert (tmp_path / "stop" / "plays" / "calibration" / "log.csv").is_file()
    assert "calibration" not in module._load_state(tmp_path / "stop")


def test_it_needs_a_box_and_sensible_counts(tmp_path, box):
    with pytest.raises(PercussionGymError, match="no joint box"):
        _refine(tmp_path / "a", None)
    with pytest.raises(PercussionGymError, match="--repeats"):
        _refine(tmp_path / "b", box, repeats=1)
    with pytest.raises(PercussionGymError, match="--search-radius"):
        _refine(tmp_path / "c", box, radius_units=4.0, bound_units=3.0)


@pytest.mark.slow  # the CLI's target at its default renders: the loop itself is the tests above
def test_the_command(tmp_path, box, capsys):
    demo = write_npz(SHORT, tmp_path / "short.npz")
    code = cli(["refine", str(demo), "--robot", TWIN, "--trials", "1", "--repeats", "2", "--joint-box", str(box),
                "--controller", "servoj:125:0.1:300", "--out", str(tmp_path / "out")])
    assert code == 0
    assert "recommended:" in capsys.readouterr().out


def test_each_window_plays_its_own_share_and_strokes():
    from agents.env_making import make_env

    env = make_env("PercussionGym/CaxixiRefine-v11", {"demo": SHORT, "controller": "servoj:125:0.1:300",
                                                       "seed_states": "train", **QUICK})

    def shares(z):
        act, played = module.window_policy(env, z), []
        obs, _ = env.reset(seed=0)
        for _ in range(3):
            action = act(obs)
            played.append(action[-6:].copy())
            obs, *_ = env.step(action)
        return np.array(played)

    try:
        z = np.zeros((3, 2))
        z[1, 0] = 2.0  # window 1 only: 0.1 more of the inversion
        before, after = shares(np.zeros((3, 2))), shares(z)
        scale = env.unwrapped.config.inversion_scale
        assert np.allclose(before, 1.0 / scale) and np.allclose(after[[0, 2]], before[[0, 2]])
        assert np.allclose(after[1], 1.1 / scale)
        with pytest.raises(PercussionGymError, match="each of the 3 windows"):
            module.window_policy(env, np.zeros((2, 2)))
    finally:
        env.close()


def test_a_resume_never_goes_on_from_another_search(tmp_path, box):
    out = tmp_path / "old"
    out.mkdir()
    module._save_state(out, {"settings": {"controller": "servoj:125:0.1:300", "popsize": 4}})  # the CMA-ES version's
    with pytest.raises(PercussionGymError, match="searched by an earlier version"):
        _refine(out, box, resume=True)
