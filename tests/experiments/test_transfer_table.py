"""scripts/experiments/generalist/transfer_table.py: G paired with the zero action state by
state, the generalist's gain over the inversion, and the per-piece search's row beside it."""

import pytest


def episodes(similarities, targets=(0, 1, 0, 1), states=(11, 12, 13, 14), ceiling=0.9):
    return [{"similarity": s, "clip_similarity": s, "ceiling_similarity": ceiling, "clip_ceiling_similarity": ceiling,
             "target_seed": t, "seed_state": k, "unstable_steps": 0} for s, t, k in zip(similarities, targets, states)]


def row(**records):
    return {"demo": "builtin:samba/1000", "controller": "servoj:125:0.1:300", "controller_spec": "servoj:125:0.1:300",
            "blas_threads": "1", "episodes": 4, "seed": 0, "records": records, "program_s": 3.0}


def test_the_summary_pairs_every_policy_with_the_zero_action_and_the_generalist_with_the_inversion():
    from scripts.experiments.generalist import transfer_table

    r = row(zero=episodes([0.1, 0.1, 0.1, 0.1]), inversion=episodes([0.5, 0.5, 0.5, 0.5]),
            generalist=episodes([0.7, 0.6, 0.7, 0.6]))
    s = transfer_table.summary(r)
    assert s["inversion_window_g"][0] == pytest.approx(0.5) and s["generalist_window_g"][0] == pytest.approx(0.55 / 0.8)
    d, ci = s["generalist_minus_inversion"]
    assert d == pytest.approx(0.15) and ci[0] >= 0.1 - 1e-9 and ci[1] <= 0.2 + 1e-9
    with pytest.raises(AssertionError):  # other states are no pair
        transfer_table.summary(row(zero=episodes([0.1] * 4), inversion=episodes([0.5] * 4, states=(1, 2, 3, 4))))


def test_the_table_shows_finished_cells_with_the_searchs_row_and_times():
    from scripts.experiments.generalist import transfer_table

    done = row(zero=episodes([0.1] * 4), inversion=episodes([0.5] * 4), generalist=episodes([0.6] * 4))
    waiting = {**row(zero=episodes([0.1] * 4), inversion=episodes([0.5] * 4)), "demo": "builtin:tilt/1000"}
    search = {"method": "cmaes_local", "style": "samba", "performer": 1000, "controller": "servoj:125:0.1:300",
              "window_gap_closure": 0.8, "window_gap_closure_ci95": [0.78, 0.82], "wall_s": 750.0}
    lines = transfer_table.markdown([done, waiting], [search, {**search, "window_gap_closure": 0.1}]).splitlines()
    assert len(lines) == 3  # the header, its rule, and the one cell the generalist has played
    cells = [c.strip() for c in lines[2].split("|")[1:-1]]
    assert cells[4].startswith("0.50") and cells[5].startswith("0.6") and cells[7].startswith("+0.100")
    assert cells[8] == "0.80 [0.78, 0.82]" and cells[9] == "3.0 / 750"  # the first search row of the cell


def test_a_controller_files_search_row_is_found_by_its_path():
    from scripts.experiments.controller import refine_table
    from scripts.experiments.generalist import transfer_table

    path = "docs/results/generalist/calibrated_in_loop.json"
    done = {**row(zero=episodes([0.1] * 4), inversion=episodes([0.5] * 4), generalist=episodes([0.6] * 4)),
            "controller": "servoj(" + "x" * 60 + ")", "controller_spec": path}  # a file: its long name
    search = {"method": "cmaes_local", "style": "samba", "performer": 1000, "controller": path,
              "window_gap_closure": 0.7, "window_gap_closure_ci95": [0.68, 0.72], "wall_s": 700.0}
    cells = [c.strip() for c in transfer_table.markdown([done], [search]).splitlines()[2].split("|")[1:-1]]
    assert cells[1] == "calibrated_in_loop.json" and cells[8] == "0.70 [0.68, 0.72]"
    assert refine_table.run_name("samba", 1000, path, "cmaes_local") == "samba_1000_calibrated_in_loop_cmaes_local"
