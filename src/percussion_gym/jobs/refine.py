"""The ``refine`` job: :func:`agents.refine.refine` (the policy, the searches, the
exports and the hearing on held-out states), and what makes its result a problem."""

from __future__ import annotations

from pathlib import Path

from percussion_gym.errors import PercussionGymError

DEMO_REFINE_STATES = 8  # held-out seed states the demo job hears the refinement on (refine's default: 16)


def run_refine(demo, out: Path, *, say, **options) -> dict:
    """The refine job, :func:`agents.refine.refine` (needs the ``rl`` extra: the policy and the searches)."""
    try:
        from agents.refine import refine
    except ImportError as exc:
        raise PercussionGymError(f"refine needs the rl extra (pip install 'percussion-gym[rl]'): {exc}") from None
    return refine(demo, out, say=say, **options)


def refine_problems(report: dict) -> list[str]:
    """What ``--strict`` fails on: the report's warnings, and a refined program that is not
    the recommended one."""
    problems = list(report["warnings"])
    if report["recommended"] != "refined":
        problems.append(f"the refined program is {report['verdict']} than the baseline on the held-out states "
                        "(the baseline is the recommended program)")
    return problems
