"""scripts/experiments/controller/refine_table.py: the table pairs a method with the inversion only
on the same seed states, keeps the first row naming a cell, and names each row's BLAS threads."""

import numpy as np


def row(method, after, states=(1, 2, 3), threads="1", g=0.5):
    return {"style": "samba", "performer": 1000, "controller": "servoj:125:0.1:300", "method": method,
            "seed_states": list(states), "window_similarity_before": 0.1, "similarity_before": 0.2,
            "window_similarity_after": float(np.mean(after)), "similarity_after": 0.3,
            "window_gap_closure": g, "window_gap_closure_ci95": [g - 0.1, g + 0.1], "gap_closure": g,
            "gap_closure_ci95": [g - 0.1, g + 0.1], "window_similarity_per_state": {"before": [0.1] * 3, "after": after},
            "checks": {"refined": {"max_velocity_ratio": 0.98, "max_acceleration_ratio": 0.5, "max_torque_ratio": 0.4}},
            "provenance": {"blas_threads": {"OPENBLAS_NUM_THREADS": threads}}}


def cells(text):
    return [[c.strip() for c in line.split("|")[1:-1]] for line in text.splitlines()[2:]]


def test_the_table_pairs_with_the_inversion_on_the_same_states_and_keeps_the_first_row():
    from scripts.experiments.controller import refine_table

    inversion = row("inversion", [0.5, 0.6, 0.7])
    local = row("cmaes_local", [0.6, 0.8, 0.7])
    other_states = row("cmaes", [0.9, 0.9, 0.9], states=(4, 5, 6), threads=None)
    later_inversion = row("inversion", [0.0, 0.0, 0.0], g=0.0)
    table = cells(refine_table.markdown([inversion, local, other_states, later_inversion]))
    by_method = {c[3]: c for c in table}
    assert len(table) == 3 and by_method["inversion"][5].startswith("0.50")  # the first inversion row
    assert by_method["cmaes_local"][7].startswith("+0.100")  # mean of (0.1, 0.2, 0.0)
    assert by_method["cmaes"][7] == "-"  # other states: no paired difference
    assert by_method["cmaes_local"][9] == "1" and by_method["cmaes"][9] == "default"
