"""List the stored contexts whose target renders lost seeds or went unstable.

    python scripts/experiments/generalist/check_renders.py runs/context_store

A render that loses seeds falls quieter from then on; when it is the ceiling render,
the ceiling can fall under the zero action (docs/results/generalist.md, "A finding").
"""

from __future__ import annotations

import pickle
import sys
from pathlib import Path


def main(folder: str) -> int:
    files = sorted(Path(folder).glob("context_*.pkl"))
    failed = 0
    for path in files:
        with path.open("rb") as handle:  # our own store: trusted pickles
            context = pickle.load(handle)
        target = context.target
        renders = [("target", r) for r in target.renders] + [("second", target.second), ("third", target.third),
                                                              ("random", target.random)]
        bad = [(name, r.n_escaped_seeds, r.unstable) for name, r in renders if r.unstable or r.n_escaped_seeds]
        if bad:
            failed += 1
            lost = ", ".join(f"{name} {n}" + (" unstable" if unstable else "") for name, n, unstable in bad)
            print(f"{context.demo.name}: {len(bad)} of {len(renders)} renders lost seeds ({lost})")
    print(f"{failed} of {len(files)} contexts have a render that lost seeds or went unstable")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1] if len(sys.argv) > 1 else "runs/context_store"))
