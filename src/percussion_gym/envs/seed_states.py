"""The seeds' starting states as a space of integer ids, split into train and test.

A caxixi's seeds never start twice from the same state, and their motion is chaotic:
two seed states give audibly different renders of the same motion. A refinement is
only worth having if it helps in expectation over that chaos, on states it has never
heard. So every episode draws a fresh state id, from one of two disjoint ranges:

* ``train`` ids in [0, 2**62): what training (and a black-box search) may see;
* ``test`` ids in [2**62, 2**63): what evaluation uses; no training ever draws one.

An id seeds the settling of the seeds (``numpy.random.default_rng([id, 0x5EED])`` in
:class:`~percussion_gym.envs.performance.Performance`) and the synthesis texture noise.
The first ids of the train range are the ``pool`` of the v0–v4 envs (``n_seed_states``
states, ids 0 … n−1) and the reference states whose mean zero-action sound the v5
observation reports (:func:`reference_states`).

The target sound is chaotic too: it is the mean of a few renders of the human's motion,
each on its own seed state, so it is one draw of that chaos (``target_seed``). Another
CPU or BLAS thread count rounds differently and so hears another draw. An evaluation
that should hold on another machine spreads its states over several fresh target draws
(:func:`evaluation_target_seeds`, ids in ``TARGET_TEST_RANGE``, which no env default
and no training run uses).
"""

from __future__ import annotations

import numpy as np

TRAIN_RANGE = (0, 2**62)  # [low, high) of the train ids
TEST_RANGE = (2**62, 2**63)  # [low, high) of the test ids: never drawn in training
SPLITS = ("train", "test", "pool")
TARGET_TEST_RANGE = (2**32, 2**33)  # [low, high) of the target_seed values evaluation draws
TARGET_STREAM = 0x7A26E7  # keeps the target draws' stream apart from the states' stream


def draw_state(rng: np.random.Generator, split: str, n_pool: int = 8) -> int:
    """A fresh state id of ``split`` from ``rng`` (``pool``: one of ids 0 … n_pool − 1)."""
    if split == "pool":
        return int(rng.integers(n_pool))
    low, high = _range(split)
    return low + int(rng.integers(0, high - low, dtype=np.uint64))


def check_state(state_id, split: str, n_pool: int = 8) -> int:
    """``state_id`` as an int, or ``ValueError`` if it is not an id of ``split``."""
    if isinstance(state_id, (bool, np.bool_)) or not isinstance(state_id, (int, np.integer)):
        raise ValueError(f"seed_state must be an integer id, got {state_id!r}")
    value = int(state_id)
    low, high = (0, int(n_pool)) if split == "pool" else _range(split)
    if not low <= value < high:
        raise ValueError(f"seed_state {value} is not a {split!r} state id: expected an integer in [{low}, {high})")
    return value


def evaluation_states(n: int, seed: int, split: str = "test") -> list[int]:
    """``n`` distinct state ids of ``split`` drawn from ``default_rng(seed)``: the states
    every policy of one evaluation plays (so that their scores are paired)."""
    if n < 1:
        raise ValueError(f"need at least one state, got n={n}")
    if split not in ("train", "test"):
        raise ValueError(f"evaluation states come from 'train' or 'test', got {split!r}")
    rng = np.random.default_rng(seed)
    ids: list[int] = []
    while len(ids) < n:  # a repeat is astronomically unlikely, but the ids must be distinct
        state = draw_state(rng, split)
        if state not in ids:
            ids.append(state)
    return ids


def evaluation_target_seeds(n: int, seed: int) -> list[int]:
    """``n`` distinct ``target_seed`` values from ``TARGET_TEST_RANGE``, drawn from
    ``default_rng([seed, TARGET_STREAM])``: the target draws one evaluation spreads its
    states over (independent of :func:`evaluation_states` with the same ``seed``)."""
    if n < 1:
        raise ValueError(f"need at least one target draw, got n={n}")
    rng = np.random.default_rng([int(seed), TARGET_STREAM])
    low, high = TARGET_TEST_RANGE
    seeds: list[int] = []
    while len(seeds) < n:
        value = low + int(rng.integers(0, high - low))
        if value not in seeds:
            seeds.append(value)
    return seeds


def reference_states(n: int) -> list[int]:
    """The ``n`` fixed train ids whose mean zero-action sound the observation reports."""
    return list(range(int(n)))


def _range(split: str) -> tuple[int, int]:
    if split == "train":
        return TRAIN_RANGE
    if split == "test":
        return TEST_RANGE
    raise ValueError(f"seed_states must be one of {SPLITS}, got {split!r}")
