"""GP vs GMM on one piece, as the percussion paper's Table 1: fit both to the
(pooled, aligned) demonstrations and measure them against the raw measurements and,
for synthetic demonstrations, against the ground truth."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.trajectory.gmm import GMMTrajectory
from percussion_gym.trajectory.gp import GPTrajectory
from percussion_gym.trajectory.metrics import model_errors

GMM_INITS = ("kmeans", "time_bins")


@dataclass
class Comparison:
    """The fitted models and the figures ``percussion-gym fit --json`` prints."""

    gp: GPTrajectory
    gmms: dict[str, GMMTrajectory]
    report: dict[str, Any] = field(default_factory=dict)


def _scores(model, fit_time_s: float, measured: Demonstration, truth: Demonstration | None) -> dict[str, Any]:
    raw = model_errors(model, measured)
    scores = {
        "position_rmse_m": raw.position_rmse_m,
        "orientation_rmse_rad": raw.orientation_rmse_rad,
        "position_max_m": raw.position_max_m,
        "orientation_max_rad": raw.orientation_max_rad,
        "n_params": int(model.n_params),
        "fit_time_s": fit_time_s,
    }
    if truth is not None:
        true = model_errors(model, truth)
        scores.update(
            position_rmse_m_vs_truth=true.position_rmse_m,
            orientation_rmse_rad_vs_truth=true.orientation_rmse_rad,
        )
    return scores


def _timed_fit(model, demos):
    start = time.perf_counter()
    model.fit(demos)
    return model, time.perf_counter() - start


def compare_models(
    demos: Sequence[Demonstration],
    *,
    truth: Demonstration | None = None,
    gp: GPTrajectory | None = None,
    gmm_init: str = "kmeans",
    gmm_seed: int = 0,
) -> Comparison:
    """Fit a GP and GMMs to ``demos`` (already on the clock of ``demos[0]``) and score
    them against ``demos[0]`` (and ``truth``). GMM rows: ``gmm``, the paper's budget
    (K = M components) with ``gmm_init``; ``gmm_equal_params``, as many scalar
    parameters as the GP, same init; ``gmm_other_init``, K = M with the other
    initialisation, because the init decides most of the gap."""
    demos = list(demos)
    measured = demos[0]
    gp, gp_time = _timed_fit(gp or GPTrajectory(), demos)
    components = {
        "paper": gp.inducing_times_.size,
        "equal_params": GMMTrajectory.components_for_budget(gp.n_params),
    }
    gmms, report = {}, {}
    n_raw = int(sum(d.valid.sum() for d in demos))
    report["n_raw_poses"] = n_raw
    report["compression"] = gp.n_params / (6 * n_raw)
    report["gp"] = _scores(gp, gp_time, measured, truth)
    report["gp"].update(lengthscale_s=gp.lengthscale_, kernel=gp.kernel, n_inducing=int(gp.inducing_times_.size))
    other_init = next(init for init in GMM_INITS if init != gmm_init)
    rows = {"gmm": ("paper", gmm_init), "gmm_equal_params": ("equal_params", gmm_init), "gmm_other_init": ("paper", other_init)}
    for key, (budget, init) in rows.items():
        model, fit_time = _timed_fit(GMMTrajectory(components[budget], init=init, seed=gmm_seed), demos)
        gmms[key] = model
        report[key] = _scores(model, fit_time, measured, truth)
        report[key].update(n_components=components[budget], init=init, budget=budget)
    report["gmm_over_gp_position"] = report["gmm"]["position_rmse_m"] / report["gp"]["position_rmse_m"]
    report["gmm_over_gp_orientation"] = report["gmm"]["orientation_rmse_rad"] / report["gp"]["orientation_rmse_rad"]
    return Comparison(gp, gmms, report)
