"""``PercussionGym/CaxixiSuite-vK``: the window env of version K + 5 (``-v4`` over v9,
the newest; ``envs.versions.SUITE_VERSIONS``) over a suite of performances.

At every reset one performance of a pool is drawn with the env's ``np_random`` (the
window env's ``demo`` list): ``n_performances`` performances of the ``split`` ("train":
performers 0–999; "test": 1000 and up, for evaluation only), drawn from ``suite_seed``,
the styles in turn (:mod:`percussion_gym.demo.suite`: the suite of performers itself; this
module is the env over it). ``demo=`` pins one performance
(or a list) instead. The spaces are the window env's, so a policy trained here runs on
the window id of the same version with any demo.

A pool, not a fresh performance per reset: each performance's context (its GP, its
target of 8 renders, the reference states' zero-action episodes) is built the first
time it is drawn and kept, 13–17 s on 2 cores (about 26 s in a SubprocVecEnv worker,
which builds serially) against about 1.3 s for a 20-window episode, so that after the
pool is built training is stepping. With ``PERCUSSION_GYM_CONTEXT_CACHE=DIR``
(:mod:`percussion_gym.envs.context_store`) every worker and every later run loads a
performance built once (about 1.5 s to the first observation; about 50 MB per performance).
"""

from __future__ import annotations

from percussion_gym.demo.suite import SuitePerformance, draw_performances
from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv

DEFAULT_POOL = 24  # performances: 8 per built-in style


def suite_pool(n_performances: int = DEFAULT_POOL, split: str = "train", suite_seed: int = 0,
               styles: tuple[str, ...] | None = None) -> list[SuitePerformance]:
    """The performances the suite env with these arguments draws from (its defaults)."""
    return draw_performances(int(n_performances), split, int(suite_seed), styles)


def make_suite_env(n_performances: int = DEFAULT_POOL, split: str = "train", suite_seed: int = 0,
                   styles: tuple[str, ...] | None = None, demo=None, **kwargs) -> CaxixiRefineEnv:
    """The window env over a pool of suite performances (module docstring); ``kwargs``:
    the window env's other arguments."""
    if "mode" in kwargs and kwargs["mode"] != "window":
        raise ValueError("the suite env is window mode (its spaces are the window env's)")
    kwargs.pop("mode", None)
    if demo is None:
        demo = [p.spec for p in suite_pool(n_performances, split, suite_seed, styles)]
    return CaxixiRefineEnv(demo=demo, mode="window", **kwargs)
