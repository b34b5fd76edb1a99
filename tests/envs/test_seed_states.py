"""Seed-state ids: the train and test splits never meet, draws are seeded, errors are clear."""

from __future__ import annotations

import numpy as np
import pytest

from percussion_gym.envs.seed_states import (
    TARGET_TEST_RANGE,
    TEST_RANGE,
    TRAIN_RANGE,
    check_state,
    draw_state,
    evaluation_states,
    evaluation_target_seeds,
    reference_states,
)


def test_splits_are_disjoint_ranges_and_draws_stay_inside():
    assert TRAIN_RANGE[1] <= TEST_RANGE[0]
    rng = np.random.default_rng(0)
    train = [draw_state(rng, "train") for _ in range(200)]
    test = [draw_state(rng, "test") for _ in range(200)]
    assert all(TRAIN_RANGE[0] <= s < TRAIN_RANGE[1] for s in train)
    assert all(TEST_RANGE[0] <= s < TEST_RANGE[1] for s in test)
    assert len(set(train)) == 200 and len(set(test)) == 200  # fresh states, not a pool
    assert max(test) > TEST_RANGE[0] + (TEST_RANGE[1] - TEST_RANGE[0]) // 2  # the whole range is used
    assert {draw_state(rng, "pool", 3) for _ in range(100)} == {0, 1, 2}


def test_draws_are_reproducible_from_the_generator():
    a = [draw_state(np.random.default_rng(7), "test") for _ in range(3)]
    assert a[0] == a[1] == a[2]
    assert evaluation_states(16, 3) == evaluation_states(16, 3)
    assert len(set(evaluation_states(16, 3))) == 16
    assert reference_states(3) == [0, 1, 2]  # the first train ids (v0-v4's pool)


@pytest.mark.parametrize("state, split, match", [
    (5, "test", "not a 'test' state id"),
    (TEST_RANGE[0], "train", "not a 'train' state id"),
    (8, "pool", r"\[0, 8\)"),
    (-1, "train", "not a 'train'"),
    (1.0, "train", "integer id"),
    (True, "train", "integer id"),
    ("3", "train", "integer id"),
])
def test_bad_state_ids_are_named(state, split, match):
    with pytest.raises(ValueError, match=match):
        check_state(state, split)


def test_unknown_split_and_bad_counts():
    with pytest.raises(ValueError, match="seed_states must be one of"):
        draw_state(np.random.default_rng(0), "validation")
    with pytest.raises(ValueError, match="at least one"):
        evaluation_states(0, 0)
    with pytest.raises(ValueError, match="'train' or 'test'"):
        evaluation_states(4, 0, "pool")
    assert check_state(np.int64(TEST_RANGE[0]), "test") == TEST_RANGE[0]


def test_evaluation_target_seeds_are_fresh_distinct_and_seeded():
    seeds = evaluation_target_seeds(6, 0)
    assert seeds == evaluation_target_seeds(6, 0) and len(set(seeds)) == 6
    assert all(TARGET_TEST_RANGE[0] <= t < TARGET_TEST_RANGE[1] for t in seeds)  # never an env default (0)
    assert evaluation_target_seeds(6, 1) != seeds
    assert evaluation_target_seeds(2, 0) == seeds[:2]  # more draws extend, never reshuffle
    with pytest.raises(ValueError, match="at least one target"):
        evaluation_target_seeds(0, 0)
