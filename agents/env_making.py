"""Making the env a script names: ``--env-id`` and ``--env-kwargs KEY=VALUE`` (values JSON
when they parse), the project's ids registered first, clear errors."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import gymnasium as gym

from percussion_gym.options import key_value_options

PERCUSSION_PREFIX = "PercussionGym/"


def parse_env_kwargs(pairs: Iterable[str] | None, flag: str = "--env-kwargs") -> dict[str, Any]:
    """Turn ``["key=value", ...]`` into a dict (values JSON-parsed when possible).

    ``window_s=1.0`` gives a float, ``demo=builtin:samba`` a string,
    ``flags=[1,2]`` a list. A pair without ``=`` or with an empty key is an error.
    """

    try:
        return key_value_options(pairs)
    except ValueError as exc:
        raise SystemExit(f"{flag}: expected key=value, got {exc.args[0]!r}") from None


def ensure_registered(env_id: str) -> None:
    """Import ``percussion_gym`` so its ids register; required for PercussionGym ids.

    Other ids (tests, Gymnasium's own, ``module:Id`` forms) tolerate the
    package being absent.
    """
    try:
        import percussion_gym  # noqa: F401  (import registers the environments)
    except ImportError as exc:
        if env_id.split(":")[-1].startswith(PERCUSSION_PREFIX):
            raise SystemExit(
                f"--env-id {env_id}: cannot import percussion_gym ({exc}); "
                "install it with `pip install -e .[rl]`"
            ) from exc


def make_env(env_id: str, env_kwargs: dict[str, Any] | None = None) -> gym.Env:
    """``gym.make(env_id, **env_kwargs)`` with registration attempted and clear errors."""
    ensure_registered(env_id)
    try:
        return gym.make(env_id, **(env_kwargs or {}))
    except gym.error.Error as exc:
        raise SystemExit(f"--env-id {env_id}: {exc}") from exc
    except TypeError as exc:
        raise SystemExit(f"--env-kwargs {env_kwargs}: rejected by {env_id}: {exc}") from exc


def env_factory(env_id: str, env_kwargs: dict[str, Any] | None = None) -> Callable[[], gym.Env]:
    """A picklable zero-argument env constructor (for DummyVecEnv/SubprocVecEnv)."""
    kwargs = dict(env_kwargs or {})

    def _make() -> gym.Env:
        return make_env(env_id, kwargs)

    return _make


def lookup_id(env_id: str) -> str:
    """The registry id without an optional ``module:`` prefix (for YAML lookups)."""
    return env_id.split(":", 1)[1] if ":" in env_id else env_id
