"""The ``fit`` job: the GP against the GMM baseline on one demonstration or several of
one piece (the paper's Table 1), and its text."""

from __future__ import annotations


def truth_of(demo):
    """The ground truth of a built-in (synthetic) demonstration, else None."""
    from percussion_gym.demo.loading import load_demonstration

    spec = demo.metadata.get("spec")
    if demo.metadata.get("source") != "synthetic" or not spec or demo.metadata.get("truth"):
        return None
    return load_demonstration(spec, truth=True)


def fit_demos(demos: list, *, inducing_dt_s: float = 0.1, lengthscale_s: float | None = None, kernel: str = "se",
              gmm_init: str = "kmeans", plot=None, save_gp=None):
    """Align the other demonstrations to the first, compare the GP and the GMM (Table 1):
    the demonstrations and the :class:`~percussion_gym.trajectory.compare.ModelComparison`.
    ``plot``: a PNG of the first demonstration, the GP and the GMM; ``save_gp``: the GP's NPZ."""
    from percussion_gym.trajectory.compare import compare_models
    from percussion_gym.trajectory.gp import GPTrajectory

    if len(demos) > 1:
        from percussion_gym.trajectory.motion_alignment import align_to_reference

        demos = [demos[0], *align_to_reference(demos[1:], demos[0])]
    gp = GPTrajectory(inducing_dt_s, lengthscale_s, kernel=kernel)
    comparison = compare_models(demos, truth=truth_of(demos[0]), gp=gp, gmm_init=gmm_init)
    comparison.report["name"] = demos[0].name if len(demos) == 1 else f"{demos[0].name} + {len(demos) - 1} aligned"
    if plot:
        from percussion_gym.trajectory.plot import plot_fit

        gmm = comparison.gmms["gmm"]
        plot_fit(demos[0], {"GP": comparison.gp, f"GMM (K = M, {gmm.init})": gmm}, plot)
    if save_gp:
        comparison.gp.save(save_gp)
    return demos, comparison


def format_fit(report: dict) -> str:
    rows = [
        ("GP", report["gp"]),
        (f"GMM K=M, {report['gmm']['init']}", report["gmm"]),
        (f"GMM equal params, {report['gmm_equal_params']['init']}", report["gmm_equal_params"]),
        (f"GMM K=M, {report['gmm_other_init']['init']}", report["gmm_other_init"]),
    ]
    has_truth = "position_rmse_m_vs_truth" in report["gp"]
    head = f"  {'model':30s} {'params':>7s} {'pos RMSE (m)':>13s} {'rot RMSE (rad)':>15s}"
    if has_truth:
        head += f" {'pos vs truth':>13s} {'rot vs truth':>13s}"
    lines = [
        f"{report['name']}: {report['n_raw_poses']} raw poses, GP of {report['gp']['n_inducing']} inducing points "
        f"(lengthscale {report['gp']['lengthscale_s']:.2f} s, {report['gp']['kernel']}), "
        f"compression {100 * report['compression']:.2f} %",
        head,
    ]
    for label, row in rows:
        line = f"  {label:30s} {row['n_params']:7d} {row['position_rmse_m']:13.4f} {row['orientation_rmse_rad']:15.4f}"
        if has_truth:
            line += f" {row['position_rmse_m_vs_truth']:13.4f} {row['orientation_rmse_rad_vs_truth']:13.4f}"
        lines.append(line)
    lines.append(
        f"  GMM (K=M, {report['gmm']['init']}) / GP: {report['gmm_over_gp_position']:.1f}x in position, "
        f"{report['gmm_over_gp_orientation']:.1f}x in orientation"
    )
    return "\n".join(lines)
