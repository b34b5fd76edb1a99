"""The opt-in disk store of demonstration contexts."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from percussion_gym.audio.render import TARGET_FIT_MATERN  # noqa: E402
from percussion_gym.demo.synthetic import perform  # noqa: E402
from percussion_gym.envs import context_store  # noqa: E402
from percussion_gym.envs import performance as perf  # noqa: E402
from percussion_gym.sim.scene import robot_scene  # noqa: E402

SHORT = perform("tilt", 2, duration_s=3.0).measured
SETTINGS = {"window_s": 1.0, "inducing_dt_s": 0.025, "target_fit": TARGET_FIT_MATERN, "window_rhythm_lag_s": 0.0,
            "n_target_renders": 1}


def test_off_by_default(monkeypatch):
    monkeypatch.delenv(context_store.CACHE_VARIABLE, raising=False)
    assert context_store.stored_path(("any", "key")) is None


def test_a_stored_context_is_loaded_by_a_later_process_with_its_baselines(tmp_path, monkeypatch):
    monkeypatch.setenv(context_store.CACHE_VARIABLE, str(tmp_path))
    monkeypatch.setattr(perf, "_CACHE", type(perf._CACHE)())
    built = perf.demo_context(SHORT, **SETTINGS)
    assert built.stored_at is not None and built.stored_at.is_file() and built.stored_at.parent == tmp_path
    model = robot_scene()
    played = perf.baselines(built, model, [5], lead_in_s=0.05, accel_limit_scale=1.5, workers=1)[0]
    # a later process: nothing in memory, and building is not allowed
    monkeypatch.setattr(perf, "_CACHE", type(perf._CACHE)())
    monkeypatch.setattr(perf, "_build_context", lambda *a, **k: pytest.fail("the stored context was not used"))
    loaded = perf.demo_context(SHORT, **SETTINGS)
    assert loaded is not built and np.array_equal(loaded.target.features.onset, built.target.features.onset)
    assert loaded.target.ceiling_similarity == built.target.ceiling_similarity
    monkeypatch.setattr(perf, "Performance", lambda *a, **k: pytest.fail("the stored baseline was played again"))
    again = perf.baselines(loaded, model, [5], lead_in_s=0.05, accel_limit_scale=1.5, workers=1)[0]
    assert again.clip_similarity == played.clip_similarity


def test_other_code_or_settings_never_read_an_old_context(tmp_path, monkeypatch):
    monkeypatch.setenv(context_store.CACHE_VARIABLE, str(tmp_path))
    key = ("demo", 1.0)
    first = context_store.stored_path(key)
    assert context_store.stored_path(("demo", 2.0)) != first
    monkeypatch.setattr(context_store, "code_fingerprint", lambda: "another program")
    assert context_store.stored_path(key) != first


def test_a_damaged_store_file_is_rebuilt_with_a_warning(tmp_path, monkeypatch):
    path = tmp_path / "context_x.pkl"
    path.write_bytes(b"not a pickle")
    with pytest.warns(UserWarning, match="cannot load the stored context"):
        assert context_store.load(path) is None
