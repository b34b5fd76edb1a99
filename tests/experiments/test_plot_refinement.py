"""scripts/experiments/refinement/plot_refinement.py: the learning-curve figure and its --gain view."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")


@pytest.fixture()
def plot(monkeypatch):
    from scripts.experiments.refinement import plot_refinement

    return plot_refinement


def ppo_run(folder: Path, gains) -> Path:
    folder.mkdir()
    with (folder / "curve.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["env_steps", "similarity", "baseline_similarity", "n"])
        for i, g in enumerate(gains):
            w.writerow([64 * (i + 1), 0.5 + g, 0.5, 64])
    return folder


def test_gain_view_plots_ppo_runs_against_their_baseline(plot, tmp_path):
    a = ppo_run(tmp_path / "a", [0.0, 0.01, 0.02, 0.03, 0.04, 0.05])
    b = ppo_run(tmp_path / "b", [0.0] * 6)
    out = tmp_path / "gain.png"
    fig = plot.main(["--ppo", str(a), str(b), "--labels", "A", "B", "--gain", "--smooth", "3",
                     "--baseline", "0.5", "--ceiling", "0.9", "--out", str(out)])
    assert out.stat().st_size > 10_000
    lines = {line.get_label(): line.get_ydata() for line in fig.axes[0].lines}
    assert lines["PPO A (3-rollout mean)"][-1] == pytest.approx(0.04)  # the last 3 gains' mean
    assert max(abs(y) for y in lines["PPO B (3-rollout mean)"]) == pytest.approx(0.0)
    assert lines["ceiling − baseline 0.400"][0] == pytest.approx(0.4)
    common = ["--ppo", str(a), "--gain", "--smooth", "1", "--baseline", "0.5", "--ceiling", "0.9"]
    assert plot.main([*common, "--out", str(tmp_path / "all.png")]).axes[0].get_xlim()[0] < 64
    zoom = plot.main([*common, "--xmin", "256", "--out", str(tmp_path / "zoom.png")])
    assert zoom.axes[0].get_xlim()[0] == 256  # zoomed on the later rollouts
    fig = plot.main(["--ppo", str(a), "--baseline", "0.5", "--ceiling", "0.9", "--out", str(tmp_path / "plain.png")])
    assert fig.axes[0].lines[0].get_ydata()[-1] == pytest.approx(0.55)  # raw similarity in the plain view


@pytest.mark.parametrize("extra, match", [(["--gain", "--cmaes", "x"], "PPO runs only"),
                                          (["--labels", "A", "B"], "2 names for 1 PPO runs")])
def test_bad_plot_arguments_are_named(plot, tmp_path, capsys, extra, match):
    a = ppo_run(tmp_path / "a", [0.0, 0.01])
    with pytest.raises(SystemExit):
        plot.main(["--ppo", str(a), "--baseline", "0.5", "--ceiling", "0.9", "--out", str(tmp_path / "x.png"), *extra])
    assert match in capsys.readouterr().err
