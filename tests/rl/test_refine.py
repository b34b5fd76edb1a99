"""``percussion-gym refine`` (agents/refine.py): the refined program exported, checked and heard."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("cma")
pytest.importorskip("mujoco")

from agents import refine as refine_module  # noqa: E402
from agents.cmaes import Evaluator  # noqa: E402
from agents.env_making import make_env  # noqa: E402
from agents.env_pools import EnvPool  # noqa: E402
from percussion_gym.cli import main  # noqa: E402
from percussion_gym.demo.readers.native import write_npz  # noqa: E402
from percussion_gym.demo.synthetic import perform  # noqa: E402
from percussion_gym.envs import FULL_ID  # noqa: E402
from percussion_gym.errors import PercussionGymError  # noqa: E402

SHORT = perform("samba", 0, duration_s=3.0).measured  # 3 windows of 1 s
QUICK = {"n_reference_states": 2, "n_target_renders": 2}
DONE_WHEN_KEYS = ("trajectory_csv", "baseline_csv", "urscript", "refined_wav", "baseline_wav")


def quiet(text):
    pass


@pytest.fixture(scope="module")
def refined_with_figures(tmp_path_factory):
    """The refined export, and the matplotlib figures it saved (by file name), so that their
    content can be checked, not only that a PNG was written."""
    from matplotlib.figure import Figure

    out, saved, real_savefig = tmp_path_factory.mktemp("refined"), {}, Figure.savefig

    def keeping(figure, *args, **kwargs):  # written atomically, through a file object: told apart by their axes
        saved["comparison.png" if len(figure.axes) == 4 else "before_after.png"] = figure
        return real_savefig(figure, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(Figure, "savefig", keeping)
        report = refine_module.refine(SHORT, out, method="policy", n_states=3, env_overrides=QUICK, say=quiet,
                                      show_progress=False)
    return out, report, saved


@pytest.fixture(scope="module")
def refined(refined_with_figures):
    return refined_with_figures[:2]


def test_the_shipped_policy_refines_and_exports_both_programs(refined):
    out, report = refined
    assert report["method"] == "policy" and report["method_details"]["trained_on"] == "builtin:samba"
    for key in ("similarity_before", "similarity_after", "gap_closure", "gap_closure_ci95"):
        assert key in report
    assert len(report["similarity_per_state"]["after"]) == 3 == len(set(report["seed_states"]))
    assert report["seed_states"][0] >= 2**62  # test split: states no training drew
    refined_csv = np.loadtxt(report["files"]["refined_csv"], delimiter=",", skiprows=1)
    baseline_csv = np.loadtxt(report["files"]["baseline_csv"], delimiter=",", skiprows=1)
    assert refined_csv.shape == baseline_csv.shape == (SHORT.t.size, 13)  # t_s, q1..q6, qd1..qd6
    assert not np.allclose(refined_csv[:, 1:7], baseline_csv[:, 1:7])
    header = (out / "refined_trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "t_s" and header[1] == "q1_rad" and header[7] == "qd1_rad_s"
    assert report["checks"]["refined"]["max_velocity_ratio"] <= 1 + refine_module.LIMIT_TOLERANCE
    assert report["checks"]["refined"]["tracking_rms_rad"] < 0.01
    for key in DONE_WHEN_KEYS:
        assert os.path.isfile(report["files"][key]), key
    assert (out / "refined_trajectory.script").read_text().startswith("def ")
    sidecar = json.loads((out / "refined_trajectory.json").read_text())
    assert sidecar["sound_settings"]["env_id"] == "PercussionGym/CaxixiRefine-v7"  # the shipped policy's version
    assert json.loads((out / "report.json").read_text())["gap_closure"] == report["gap_closure"]


def test_a_program_refined_on_an_older_version_is_heard_and_judged_on_the_newest(refined, monkeypatch):
    from percussion_gym.envs.versions import LATEST

    out, report = refined
    newest = report["newest"]
    assert newest["env_id"] == f"PercussionGym/CaxixiRefine-v{LATEST}" != report["settings"]["env_id"]
    assert len(newest["similarity_per_state"]["before"]) == len(report["seed_states"])
    assert newest["similarity_per_state"] != report["similarity_per_state"]  # another physics, heard anew
    assert report["recommended"] == ("refined" if report["verdict"] == newest["verdict"] == "better" else "baseline")
    # better on the policy's version but worse on the newest: the baseline is recommended, and said so
    said = []
    monkeypatch.setattr(refine_module, "verdict", lambda g, ci: "better" if g == report["gap_closure"] else "worse")
    again = refine_module.refine(SHORT, out.parent / "again", method="policy", n_states=3, env_overrides=QUICK,
                                 say=said.append, show_progress=False)
    assert again["verdict"] == "better" and again["newest"]["verdict"] == "worse"
    assert again["recommended"] == "baseline" and again["files"]["urscript"] == again["files"]["baseline_urscript"]
    assert any("physics the refined program is worse" in line for line in said)


def test_the_refined_inducing_values_load_as_a_gp(refined):
    from percussion_gym.trajectory.gp import GPTrajectory

    _, report = refined
    gp = GPTrajectory.load(report["files"]["refined_inducing"])
    position, _ = gp.predict(SHORT.t)
    assert gp.inducing_values_.shape == (121, 6) and np.isfinite(position).all()


def test_written_files_are_readable_by_others(refined):
    out, _ = refined
    mask = os.umask(0o022)
    os.umask(mask)
    for path in out.iterdir():
        mode = stat.S_IMODE(path.stat().st_mode)
        assert mode == 0o666 & ~mask, (path.name, oct(mode))


def test_limit_warnings_name_only_what_the_refinement_broke():
    within, over = {"max_velocity_ratio": 1.0, "max_acceleration_ratio": 0.9}, {"max_velocity_ratio": 1.0,
                                                                                  "max_acceleration_ratio": 1.2}
    assert refine_module.limit_warnings(within, within) == []
    assert "acceleration" in refine_module.limit_warnings(within, over)[0]
    assert refine_module.limit_warnings(over, over) == []  # the baseline did not meet it either
    far = {"max_velocity_ratio": 1.0, "max_acceleration_ratio": 1.5}
    assert "acceleration" in refine_module.limit_warnings(over, far)[0]  # over too, but the refined is far worse
    assert "unstable" in refine_module.limit_warnings(within, {**within, "sim_unstable": True})[0]
    fast = {"max_velocity_ratio": 1.05, "max_acceleration_ratio": 0.9}
    assert "UR3's joint speed limit" in refine_module.limit_warnings(fast, fast)[0]  # a hardware limit: always


def test_the_verdict_needs_the_whole_interval_on_one_side():
    assert refine_module.verdict(0.4, [0.38, 0.44]) == "better"
    assert refine_module.verdict(-0.9, [-1.1, -0.8]) == "worse"
    assert refine_module.verdict(0.01, [-0.01, 0.03]) == "not shown better"
    assert refine_module.verdict(None, None) == "not shown better"


def test_meet_limits_exports_a_program_within_the_acceleration_limit(tmp_path):
    report = refine_module.refine(SHORT, tmp_path, method="policy", n_states=2, env_overrides=QUICK, say=quiet,
                                  show_progress=False, meet_limits=True, track=False)
    assert report["checks"]["refined"]["max_acceleration_ratio"] <= 1 + refine_module.LIMIT_TOLERANCE
    assert report["warnings"] == [] and report["method_details"]["meet_limits_rms_change_rad"]["refined"] < 1e-3


def test_a_policy_that_does_not_fit_is_an_error_or_gives_way_to_the_default(tmp_path):
    half = {**QUICK, "window_s": 0.5}  # 20 inducing points per window: not the shipped policy's spaces
    with pytest.raises(PercussionGymError, match="shape"):
        refine_module.refine(SHORT, tmp_path / "a", method="policy", n_states=2, env_overrides=half, say=quiet,
                             show_progress=False, track=False)
    report = refine_module.refine(SHORT, tmp_path / "b", n_states=2, env_overrides=half, say=quiet,
                                  show_progress=False, track=False)
    assert report["method"] == "inversion"  # no policy was trained on this demo (and v10): the model inversion
    report = refine_module.refine(SHORT, tmp_path / "c", budget=12, n_states=2, env_overrides=half, say=quiet,
                                  show_progress=False, track=False, env_version=9)
    assert report["method"] == "cmaes" and report["method_details"]["episodes"] == 2  # v9 has no inversion: the search
    assert report["method_details"]["start"] == "zero"  # from the zero action (v9's action has no inversion)


def test_pooled_evaluations_equal_serial_ones():
    kwargs = {"demo": SHORT, **QUICK}
    env = make_env(FULL_ID, kwargs)
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, env.action_space.shape).astype(np.float32) for _ in range(3)]
    serial = Evaluator(env, seed=5).many(actions)
    with EnvPool(FULL_ID, kwargs, workers=2) as pool:
        pooled = Evaluator(env, seed=5, pool=pool).many(actions)
    env.close()
    assert pooled == serial and len(set(serial)) == 3


def test_bad_arguments_are_clear_errors(tmp_path):
    for kwargs, match in (({"n_states": 1}, "states"), ({"workers": 0}, "workers"), ({"method": "sgd"}, "method"),
                          ({"budget": 0}, "budget"), ({"policy": "nosuch"}, "nosuch")):
        with pytest.raises(PercussionGymError, match=match):
            refine_module.refine(SHORT, tmp_path, say=quiet, env_overrides=QUICK, **{"method": "policy", **kwargs})


def test_the_command_prints_the_done_when_keys(tmp_path, capsys):
    demo = write_npz(SHORT, tmp_path / "short.npz")
    assert main(["refine", str(demo), "--out", str(tmp_path / "out"), "--states", "2", "--no-track", "--json",
                 "--method", "policy"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(DONE_WHEN_KEYS) <= set(report["files"])
    assert json.loads((tmp_path / "out" / "report.json").read_text()) == report  # what it printed is what it wrote
    # the figures are the paired per-state scores' own: means, G and its interval
    before, after = (np.array(report["similarity_per_state"][k]) for k in ("before", "after"))
    assert before.size == after.size == 2 and len(set(report["seed_states"])) == 2
    assert report["similarity_before"] == pytest.approx(before.mean()) and report["similarity_after"] == pytest.approx(after.mean())
    ceiling = report["ceiling_similarity"]
    assert 0 < before.max() and after.max() <= 1 and 0 < ceiling <= 1
    g = (after.mean() - before.mean()) / (ceiling - before.mean())
    assert report["gap_closure"] == pytest.approx(g)
    low, high = report["gap_closure_ci95"]
    assert low <= g <= high
    assert report["verdict"] == refine_module.verdict(report["gap_closure"], report["gap_closure_ci95"])


def test_strict_exits_1_when_the_refined_program_breaks_a_limit(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(refine_module, "limit_warnings", lambda baseline, refined: ["the refined program reaches 2x"])
    demo = write_npz(SHORT, tmp_path / "short.npz")
    assert main(["refine", str(demo), "--out", str(tmp_path / "out"), "--states", "2", "--no-track", "--strict",
                 "--method", "policy", "--json"]) == 1
    captured = capsys.readouterr()
    assert "--strict" in captured.err
    report = json.loads(captured.out)
    # the offending program is never written; the baseline is, and it is the recommended one
    assert report["refined_exported"] is False and report["recommended"] == "baseline"
    assert not list((tmp_path / "out").glob("refined*.csv")) and not (tmp_path / "out" / "refined_inducing.npz").exists()
    assert report["files"]["trajectory_csv"] == report["files"]["baseline_csv"]
    assert (tmp_path / "out" / "report.json").is_file()


def test_an_export_folder_is_never_replaced_without_overwrite(tmp_path, capsys):
    demo = write_npz(SHORT, tmp_path / "short.npz")
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_text("an earlier export")
    assert main(["refine", str(demo), "--out", str(out), "--states", "2", "--no-track", "--method", "policy"]) == 2
    assert "already holds an export (report.json)" in capsys.readouterr().err
    assert (out / "report.json").read_text() == "an earlier export"
    assert main(["refine", str(demo), "--out", str(out), "--states", "2", "--no-track", "--method", "policy",
                 "--overwrite"]) == 0
    assert json.loads((out / "report.json").read_text())["demo"]
    assert main(["refine", str(demo), "--out", str(out), "--resume", "--overwrite"]) == 2
    assert "pick one" in capsys.readouterr().err


@pytest.mark.long
def test_ppo_trains_to_its_budget_and_resumes(tmp_path):
    demo = str(write_npz(SHORT, tmp_path / "short.npz"))
    options = {"demo_source": demo, "method": "ppo", "n_states": 2, "env_overrides": QUICK, "say": quiet,
               "show_progress": False, "track": False}
    first = refine_module.refine(SHORT, tmp_path / "out", budget=128, **options)
    assert first["method"] == "ppo" and first["method_details"]["resumed_at"] is None
    assert (tmp_path / "out" / "ppo" / "model.zip").is_file()
    again = refine_module.refine(SHORT, tmp_path / "out", budget=256, **options)
    assert again["method_details"]["resumed_at"] == 128
    run = json.loads((tmp_path / "out" / "ppo" / "run.json").read_text())
    assert run["num_timesteps"] == 256


def test_ppo_without_resume_trains_its_whole_budget_anew(tmp_path, monkeypatch):
    """resume=False (the command's --overwrite) over a run that exists: train_ppo is asked for the
    whole budget with --overwrite, not to resume (the training itself: the test above)."""
    from agents import train_ppo

    asked = []
    monkeypatch.setattr(train_ppo, "latest_model", lambda run_dir: (run_dir / "model.zip", 128))
    monkeypatch.setattr(train_ppo, "main", asked.append)
    monkeypatch.setattr(refine_module, "_load_policy", lambda env, run_dir, env_id: (None, {}))
    monkeypatch.setattr(refine_module, "_finish_episode", lambda env, act, seed, state: "played")
    for resume, flag, steps in ((False, "--overwrite", "256"), (True, "--resume", "128")):
        played, details = refine_module._ppo_program(None, QUICK, "short.npz", 256, 0, 1, tmp_path, quiet, False, resume)
        argv = asked.pop()
        assert played == "played" and flag in argv and argv[argv.index("--timesteps") + 1] == steps
        assert details["resumed_at"] == (128 if resume else None)


def test_the_figures_show_the_reported_numbers(refined_with_figures):
    import matplotlib.image

    out, report, saved = refined_with_figures
    for key, size_in in (("comparison_png", (13, 2.6 * 4)), ("before_after_png", (13, 7.5))):
        image = matplotlib.image.imread(report["files"][key])  # a PNG that opens, at its size, not blank
        assert image.shape[:2] == (round(size_in[1] * 90), round(size_in[0] * 90))
        assert image[..., :3].std() > 0.05
    onsets, states, terms = saved["before_after.png"].axes
    # the paired lines: one per held-out state, from its similarity before to after
    before, after = report["similarity_per_state"]["before"], report["similarity_per_state"]["after"]
    paired = [line.get_ydata() for line in states.get_lines() if line.get_linestyle() != "--"]
    assert sorted(map(tuple, paired)) == sorted(zip(before, after))
    assert f"G {report['gap_closure']:.2f}" in states.get_title() and f"{len(before)} held-out" in states.get_title()
    ceiling = [line for line in states.get_lines() if line.get_linestyle() == "--"]
    assert len(ceiling) == 1 and ceiling[0].get_ydata()[0] == pytest.approx(report["ceiling_similarity"])
    # the terms' bars: baseline then refined, in the report's order
    names = [label.get_text() for label in terms.get_xticklabels()]
    heights = [bar.get_height() for bar in terms.patches]
    assert names == list(report["terms_before"])
    assert heights == pytest.approx([report["terms_before"][k] for k in names] + [report["terms_after"][k] for k in names])
    assert [line.get_label() for line in onsets.get_lines()] == ["target (human motion)", "baseline (zero action)",
                                                                 "refined (policy)"]
    comparison = saved["comparison.png"].axes
    assert [ax.get_title() for ax in comparison[:3]] == ["target (human motion): spectrogram",
                                                        "baseline (zero action): spectrogram",
                                                        "refined (policy): spectrogram"]


@pytest.mark.parametrize("script", ["train_ppo", "cmaes"])
def test_the_agent_scripts_refuse_an_out_that_is_a_file_before_any_work(tmp_path, script):
    import importlib

    taken = tmp_path / "taken"
    taken.write_text("x")
    module = importlib.import_module(f"agents.{script}")
    with pytest.raises(SystemExit, match="existing file"):
        module.main(["--env-id", "PercussionGym/NoSuchEnv-v0", "--out", str(taken)])


def test_refine_plays_the_version_its_policy_was_trained_on(tmp_path):
    """A policy hears the env it learned on: the shipped samba policy's run names v7, the
    older one's v5, so refine plays those; a search (or a policy that names no window
    version) plays the newest."""
    from percussion_gym.envs.versions import LATEST

    assert refine_module.played_version(None, None) == refine_module.played_version(None, "policy") == 7
    assert refine_module.played_version("ppo_samba", None) == 5
    assert refine_module.played_version(None, "cmaes") == refine_module.played_version(None, "ppo") == LATEST
    suite_run = tmp_path / "suite_run"
    suite_run.mkdir()
    (suite_run / "model.zip").write_bytes(b"")
    (suite_run / "run.json").write_text(json.dumps({"env_id": "PercussionGym/CaxixiSuite-v1"}))
    assert refine_module.played_version(suite_run, None) == LATEST
    (suite_run / "run.json").write_text(json.dumps({"env_id": "percussion_gym:PercussionGym/CaxixiRefine-v3"}))
    assert refine_module.played_version(suite_run, None) == 3
    assert refine_module.played_version(tmp_path / "missing", None) == LATEST  # refine's policy loading says why


def test_an_asked_env_version_wins_and_an_unknown_one_is_named(tmp_path):
    """--env-version plays an older version's settings (the reach table's v6 column)
    whatever the method or the policy; a version that does not exist is a clear error."""
    assert refine_module.played_version(None, "cmaes", 6) == refine_module.played_version(None, None, 6) == 6
    with pytest.raises(PercussionGymError, match="--env-version must be one of"):
        refine_module.played_version(None, "cmaes", 99)
    with pytest.raises(SystemExit):
        main(["refine", "builtin:samba", "--out", str(tmp_path / "r"), "--env-version", "v6"])


def test_the_default_method_is_a_policy_only_on_its_own_demo_and_the_newest_version(tmp_path):
    from percussion_gym.demo.loading import load_demonstration
    from percussion_gym.envs import versioned_id
    from percussion_gym.envs.versions import LATEST

    samba = load_demonstration("builtin:samba")
    assert refine_module.default_method(None, "builtin:samba", samba) == "inversion"  # the shipped policy learnt v7
    run = tmp_path / "run"
    run.mkdir()
    (run / "model.zip").write_bytes(b"")
    (run / "run.json").write_text(json.dumps({"env_id": versioned_id("CaxixiRefine", LATEST),
                                              "env_kwargs": {"demo": "builtin:samba"}}))
    assert refine_module.default_method(run, "builtin:samba", samba) == "policy"  # its own demo, the newest version
    assert refine_module.default_method(run, None, samba) == "policy"  # the same recording, passed without its source
    assert refine_module.default_method(run, None, SHORT) == "inversion"  # the same name, another (3 s) take
    assert refine_module.default_method(run, "builtin:eighths", load_demonstration("builtin:eighths")) == "inversion"
    assert refine_module.default_method("nosuch", "builtin:samba", samba) == "inversion"


def test_the_inversion_refines_on_the_asked_controller_and_older_versions_refuse_one(tmp_path):
    report = refine_module.refine(SHORT, tmp_path / "inv", method="inversion", n_states=2, say=quiet,
                                  env_overrides={**QUICK, "controller": "servoj:125:0.1:300"}, show_progress=False,
                                  track=False)
    assert report["settings"]["controller"] == "servoj:125:0.1:300" and report["method"] == "inversion"
    assert report["window_similarity_after"] > report["window_similarity_before"] + 0.2
    assert "servoj(q, 0, 0, 0.0080, 0.1, 300)" in Path(report["files"]["refined_urscript"]).read_text()
    sidecar = json.loads(Path(report["files"]["refined_sidecar"]).read_text())
    assert sidecar["heard_with_controller"] == sidecar["urscript_controller"] == "servoj:125:0.1:300"
    checks = report["checks"]["refined"]
    assert checks["sides"]["velocity"] == "the commands per control cycle" and checks["max_velocity_ratio"] <= 1.0
    for kwargs, match in (({"env_version": 9, "method": "cmaes"}, "--controller needs env v10"),
                          ({"method": "cmaes", "env_overrides": {**QUICK, "controller": "randomized"}}, "one controller"),
                          ({"method": "cmaes", "env_overrides": {**QUICK, "controller": "servoj:200:0.1:300"}}, "rate_hz")):
        options = {"env_overrides": {**QUICK, "controller": "cb3"}, **kwargs}
        with pytest.raises(PercussionGymError, match=match):
            refine_module.refine(SHORT, tmp_path / "bad", n_states=2, say=quiet, show_progress=False, **options)
    with pytest.raises(PercussionGymError, match="--method inversion needs an env version"):
        refine_module.refine(SHORT, tmp_path / "v9", method="inversion", env_version=9, n_states=2, say=quiet,
                             env_overrides=QUICK, show_progress=False)


def test_the_local_search_starts_at_the_inversion(tmp_path):
    """--cmaes-start inversion: a budget of fewer episodes than a population never moves the
    search's mean, so the answer is the inversion's program, heard the same on the same states."""
    common = {"n_states": 2, "env_overrides": QUICK, "say": quiet, "show_progress": False, "track": False}
    inverted = refine_module.refine(SHORT, tmp_path / "inv", method="inversion", **common)
    searched = refine_module.refine(SHORT, tmp_path / "cma", method="cmaes", budget=12, cmaes_start="inversion", **common)
    details = searched["method_details"]
    assert details["episodes"] < details["popsize"] and details["start"] == "inversion"
    assert details["sigma0"] < refine_module.CMAES_STARTS["zero"].sigma0 and details["seed_states"] == "one per generation"
    assert searched["window_similarity_per_state"]["after"] == inverted["window_similarity_per_state"]["after"]
    with pytest.raises(PercussionGymError, match="--cmaes-start must be one of"):
        refine_module.refine(SHORT, tmp_path / "bad", method="cmaes", cmaes_start="best", **common)
    with pytest.raises(PercussionGymError, match="--cmaes-start inversion needs an env version"):
        refine_module.refine(SHORT, tmp_path / "v9", method="cmaes", cmaes_start="inversion", env_version=9, **common)


@pytest.fixture(scope="module")
def searched_newest(tmp_path_factory):
    """A tiny CMA-ES search on the newest env (v11): the program it exports, as played."""
    out = tmp_path_factory.mktemp("newest")
    return out, refine_module.refine(SHORT, out, method="cmaes", budget=12, n_states=2, env_overrides=QUICK, say=quiet,
                                     show_progress=False, track=False)


def test_the_newest_env_exports_programs_within_the_limits_without_meet_limits(searched_newest):
    _, report = searched_newest
    assert report["settings"]["env_id"].endswith("-v11") and report["meet_limits"] is False
    assert report["settings"]["tracking"] == "feedforward"
    assert report["method_details"]["search"].startswith("one CMA-ES per window")  # v7's and v8's action has a window basis
    assert report["method_details"]["start"] == "inversion"  # v10's default: the local search around the inversion
    for name in ("baseline", "refined"):
        assert report["checks"][name]["max_velocity_ratio"] <= 1 + 1e-6
        assert report["checks"][name]["max_acceleration_ratio"] <= 1 + 1e-6
    assert not any("limit" in w for w in report["warnings"])


def test_the_exported_program_names_the_placement_and_the_mounting(searched_newest):
    out, report = searched_newest
    sidecar = json.loads((out / "refined_trajectory.json").read_text())
    assert sidecar["mounting"]["name"] == "optimised"
    assert len(sidecar["mounting"]["urscript_tcp"]) == 6 and "yaw_rad" in sidecar["base_transform"]
    assert report["placement"]["placement"] == "optimised"
    script = (out / "refined_trajectory.script").read_text()
    tcp = ", ".join(f"{v:.6f}" for v in sidecar["mounting"]["urscript_tcp"])
    assert f"set_tcp(p[{tcp}])" in script and script.index("set_tcp") < script.index("send([")


def test_a_program_not_shown_better_is_not_recommended(searched_newest):
    _, report = searched_newest
    expected = "refined" if report["verdict"] == "better" else "baseline"
    assert report["recommended"] == expected
    assert report["files"]["trajectory_csv"] == report["files"][f"{expected}_csv"]
    assert report["files"]["urscript"] == report["files"][f"{expected}_urscript"]


def test_strict_exits_1_when_the_refined_program_is_not_better(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(refine_module, "verdict", lambda g, ci: "worse")
    demo = write_npz(SHORT, tmp_path / "short.npz")
    assert main(["refine", str(demo), "--out", str(tmp_path / "out"), "--states", "2", "--no-track", "--strict",
                 "--method", "policy"]) == 1
    err = capsys.readouterr().err
    assert "worse than the baseline" in err
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["recommended"] == "baseline" and report["files"]["trajectory_csv"].endswith("baseline_trajectory.csv")


def test_an_undefined_gap_closure_is_reported_not_a_crash(refined):
    _, report = refined
    text = refine_module.format_report({**report, "gap_closure": None, "gap_closure_ci95": None})
    assert "undefined" in text


def test_the_tracking_check_plays_the_versions_servo():
    """v8's programs are checked as v8 plays them: with the torque feedforward, which follows
    a fast shake far closer than v7's PD alone (same limits, same torque clamp)."""
    from types import SimpleNamespace

    t = np.arange(0.0, 1.5, 1.0 / 300.0)
    home = np.array([np.pi, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
    q = home + np.array([0.02, 0.02, 0.02, 0.12, 0.12, 0.12]) * np.minimum(t / 0.3, 1)[:, None] * np.sin(8 * np.pi * t)[:, None]
    program = SimpleNamespace(t_s=t, q_rad=q, qd_rad_s=np.gradient(q, t, axis=0))
    limits = np.full(6, 1e3)
    pd = refine_module._limit_check(program, limits, True, "pd")
    fed = refine_module._limit_check(program, limits, True, "feedforward")
    assert fed["tracking_rms_rad"] < 0.2 * pd["tracking_rms_rad"] and fed["torque_saturated_fraction"] == 0
