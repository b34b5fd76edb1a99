"""The generalist: the controller model's inversion, with four gains learned over
performances and controllers, that reads the controller from the observation (env v11+).

Each window's six inversion shares (one per joint, the last six action values) are

    share_j = 1 + share + per_delay · delay_j + per_gain_loss · (1 − |H_j(4 Hz)|)

(``delay_j`` the joint's low-frequency delay / 0.1 s, ``|H_j(4 Hz)|`` its response's gain at
4 Hz: the observation's ``controller`` slice, sim.controller.controller_features), and its
60 bump values the feedforward policy's stroke scaling ``amp · (x − the window's mean)``,
fitted to the bumps (agents/feedforward_policy.py). All four gains at 0 play the model's
inversion exactly (share 1, no bumps).

Why these: on the built-ins the share that sounds best is 1 under the export default and
about 1.2-1.3 under URScript's 0.1 s / 300, where the inversion's commands fall short
(docs/results/generalist.md); the controller's delay and its loss of gain where the strokes
are tell the two apart, and a share that is a function of them carries over to a
controller the search never played. ``agents/train_feedforward.py --family generalist``
learns the gains with CMA-ES over the suite's train performances under
``controller="randomized"``; ``agents/pretrained/generalist`` is the shipped answer.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.feedforward_policy import FeedforwardGains, UnitGains, feedforward_policy, load_gains
from percussion_gym.sim.controller import N_CONTROLLER_FEATURES, N_JOINTS

# a gain's search unit: a change of one unit moves the share (or the strokes) by half of what
# separates a good program from a poor one (share 1.1 under the export default loses 0.06-0.15)
GAIN_UNITS = {"share": 0.05, "per_delay": 0.1, "per_gain_loss": 0.2, "amp": 0.03}
FILE_KIND = "percussion_gym.generalist"
DELAY, GAIN_4HZ = 0, 3  # columns of a joint's controller features (sim.controller.controller_features)


@dataclass(frozen=True)
class GeneralistGains(UnitGains):
    """The generalist's four gains (module docstring)."""

    UNITS = GAIN_UNITS
    KIND = FILE_KIND

    share: float = 0.0
    per_delay: float = 0.0
    per_gain_loss: float = 0.0
    amp: float = 0.0

    def shares(self, controller_obs: np.ndarray) -> np.ndarray:
        """The six joints' shares of the inversion for the observation's controller slice."""
        features = np.asarray(controller_obs, dtype=np.float64).reshape(N_JOINTS, N_CONTROLLER_FEATURES)
        return 1.0 + self.share + self.per_delay * features[:, DELAY] + self.per_gain_loss * (1.0 - features[:, GAIN_4HZ])


def generalist_policy(env, gains: GeneralistGains):
    """``obs -> action`` on a window env of v11+ (the inversion's shares in its action, the
    controller in its observation); a clear ValueError on any other env."""
    core = env.unwrapped
    scale = getattr(getattr(core, "config", None), "inversion_scale", None)
    slices = getattr(core, "observation_slices", {})
    if scale is None or "controller" not in slices:
        raise ValueError("the generalist plays window envs that invert the controller and observe it "
                         "(PercussionGym/CaxixiRefine-v11 or newer)")
    strokes = feedforward_policy(env, FeedforwardGains(amp=gains.amp))  # the bump values (v7's basis), shares 0
    controller = slices["controller"]
    n_bumps = env.action_space.shape[0] - N_JOINTS

    def policy(obs: np.ndarray) -> np.ndarray:
        action = strokes(obs)
        action[n_bumps:] = np.clip(gains.shares(obs[controller]) / scale, -1.0, 1.0)
        return action

    return policy


def load_generalist(path: Path) -> tuple[GeneralistGains, dict[str, Any]]:
    """The generalist's gains in ``path`` (its ``generalist.json``) and the file's run info."""
    return load_gains(Path(path), GeneralistGains)


GENERALIST_FILE = "generalist.json"  # a generalist's folder (agents/pretrained/generalist) holds this


def generalist_file(path: Path) -> Path | None:
    """``path`` itself (a generalist ``.json``) or ``path/generalist.json``, when it is a
    generalist; None for anything else (an SB3 run, a missing path)."""
    path = Path(path)
    candidate = path / GENERALIST_FILE if path.is_dir() else path
    if candidate.suffix != ".json" or not candidate.is_file():
        return None
    try:
        return candidate if json.loads(candidate.read_text()).get("kind") == FILE_KIND else None
    except (OSError, ValueError, AttributeError):
        return None


def window_env_id(trained_env_id: str) -> str:
    """The window env id of the version a generalist was trained on (its suite id's), which
    plays one performance: what evaluate and refine play it on."""
    from percussion_gym.envs import SUITE, WINDOW, id_version, versioned_id
    from percussion_gym.envs.versions import SUITE_VERSIONS

    suite_version = id_version(trained_env_id, SUITE)
    if suite_version is not None and suite_version in SUITE_VERSIONS:
        return versioned_id(WINDOW, SUITE_VERSIONS[suite_version])
    return str(trained_env_id).split(":")[-1]
