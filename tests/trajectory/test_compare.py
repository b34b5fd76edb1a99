"""GP vs GMM comparison, the fit command and multi-demonstration learning."""

import json

import numpy as np
import pytest

from percussion_gym.cli import main
from percussion_gym.demo.loading import load_demonstration
from percussion_gym.demo.synthetic import retake
from percussion_gym.trajectory.compare import compare_models
from percussion_gym.trajectory.gp import GPTrajectory
from percussion_gym.trajectory.metrics import model_errors
from percussion_gym.trajectory.motion_alignment import align_to_reference


@pytest.fixture(scope="module")
def samba():
    return load_demonstration("builtin:samba"), load_demonstration("builtin:samba", truth=True)


def test_report_has_every_figure_and_the_paper_gap(samba):
    measured, truth = samba
    report = compare_models([measured], truth=truth).report
    assert report["n_raw_poses"] == measured.valid.sum()
    assert report["compression"] == pytest.approx(201 * 6 / (6 * measured.valid.sum()))
    for key in ("gp", "gmm", "gmm_equal_params", "gmm_other_init"):
        for field in ("position_rmse_m", "orientation_rmse_rad", "n_params", "position_rmse_m_vs_truth", "orientation_rmse_rad_vs_truth"):
            assert np.isfinite(report[key][field])
    assert report["gmm"]["init"] == "kmeans" and report["gmm_other_init"]["init"] == "time_bins"
    assert report["gmm"]["n_components"] == 201 and report["gmm_equal_params"]["n_params"] <= report["gp"]["n_params"]
    assert report["gmm_over_gp_position"] > 4  # the paper's GMM is clearly worse (5-13x there)


def test_fit_command_json(capsys):
    assert main(["fit", "builtin:tilt", "--json", "--lengthscale-s", "0.15"]) == 0
    report = json.loads(capsys.readouterr().out)
    for key in ("n_raw_poses", "compression", "gp", "gmm"):
        assert key in report
    assert report["gp"]["position_rmse_m"] <= 0.006 and "position_rmse_m_vs_truth" in report["gmm"]


def test_fit_command_table_plot_and_save(tmp_path, capsys):
    png, npz = tmp_path / "fit.png", tmp_path / "gp.npz"
    assert main(["fit", "builtin:eighths", "--plot", str(png), "--save-gp", str(npz)]) == 0
    out = capsys.readouterr().out
    assert "GMM K=M, kmeans" in out and "compression" in out
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert GPTrajectory.load(npz).n_params == 1206


def test_pooling_aligned_retakes_needs_the_alignment(samba):
    # Four takes of one performance with different timing: pooled without alignment
    # the GP averages strokes that do not line up; aligned, it is as good as one take.
    _, truth = samba
    takes = [retake(truth, seed) for seed in range(1, 5)]
    exact = retake(truth, 1, noise=False)
    one = model_errors(GPTrajectory(lengthscale_s=0.15).fit(takes[0]), exact)
    unaligned = model_errors(GPTrajectory(lengthscale_s=0.15).fit(takes), exact)
    aligned = model_errors(GPTrajectory(lengthscale_s=0.15).fit([takes[0], *align_to_reference(takes[1:], takes[0])]), exact)
    assert unaligned.position_rmse_m > 3 * aligned.position_rmse_m
    assert aligned.position_rmse_m < 1.2 * one.position_rmse_m
    assert aligned.orientation_rmse_rad < 1.2 * one.orientation_rmse_rad


def test_retake_is_deterministic_and_timed_differently(samba):
    _, truth = samba
    a, b = retake(truth, 3), retake(truth, 3)
    np.testing.assert_array_equal(a.position, b.position)
    c = retake(truth, 4)
    assert a.metadata["retake"]["tempo_change"] != c.metadata["retake"]["tempo_change"]
    assert abs(a.metadata["retake"]["tempo_change"]) <= 0.02
