"""The opt-in disk store of demonstration contexts."""

from __future__ import annotations

import dataclasses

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


def _fingerprint_of(context) -> tuple:
    """Numbers that tell two builds of a context apart."""
    return (float(context.target.ceiling_similarity), context.target.features.onset.tobytes(),
            context.gp.inducing_values_.tobytes())


def _build_in_child(folder: str, builds: str, queue) -> None:
    """A process that asks the store for SHORT's context and reports its numbers."""
    import os

    os.environ[context_store.CACHE_VARIABLE] = folder
    perf._CACHE.clear()
    real = perf._build_context

    def counted(*args, **kwargs):
        with open(builds, "a") as handle:
            handle.write(f"{os.getpid()}\n")
        return real(*args, **kwargs)

    perf._build_context = counted
    queue.put(_fingerprint_of(perf.demo_context(SHORT, **SETTINGS)))


def test_two_processes_building_one_key_at_once_get_the_numbers_of_a_serial_build(tmp_path, monkeypatch):
    import multiprocessing

    monkeypatch.delenv(context_store.CACHE_VARIABLE, raising=False)
    monkeypatch.setattr(perf, "_CACHE", type(perf._CACHE)())
    serial = _fingerprint_of(perf.demo_context(SHORT, **SETTINGS))
    store, builds = tmp_path / "store", tmp_path / "builds.txt"
    fork = multiprocessing.get_context("fork")
    queue = fork.Queue()
    children = [fork.Process(target=_build_in_child, args=(str(store), str(builds), queue)) for _ in range(2)]
    for child in children:
        child.start()
    answers = [queue.get(timeout=300) for _ in children]
    for child in children:
        child.join(timeout=60)
        assert child.exitcode == 0
    assert answers[0] == answers[1] == serial
    assert len(builds.read_text().split()) == 1  # the loser waited and loaded the winner's file
    assert len([p for p in store.iterdir() if p.is_file()]) == len(list(store.glob("context_*.pkl"))) == 1
    assert not list(store.glob("*.lock")) and not list(store.glob(".*"))  # no lock or temporary left


@pytest.mark.parametrize("content", ["", "another-host 1\n", "{host} 999999999\n", "not a lock\n"])
def test_a_lock_file_no_process_holds_is_no_lock(tmp_path, content):
    """Left empty, by another host, by a dead process or by another program: taken at once."""
    import socket
    import time

    path = tmp_path / "context_x.pkl"
    (tmp_path / "context_x.pkl.lock").write_text(content.format(host=socket.gethostname()))
    start = time.monotonic()
    built = context_store.load_or_build(path, lambda: _Entry(7))
    assert time.monotonic() - start < context_store.WAIT_REPORT_S
    assert built == _Entry(7) and context_store.load(path) == _Entry(7) and not (tmp_path / "context_x.pkl.lock").exists()


def _hold_lock(lock: str, ready) -> None:
    """A writer that takes the lock and never finishes (until it is killed)."""
    import time
    from pathlib import Path

    assert context_store._take_lock(Path(lock)) is not None
    ready.set()
    time.sleep(600)


def _race_for(path: str, builds: str, start, queue) -> None:
    """A process that asks the store for an entry at the same moment as another; its build is slow."""
    import os
    import time
    from pathlib import Path

    def build():
        with open(builds, "a") as handle:
            handle.write(f"{os.getpid()}\n")
        time.sleep(0.5)
        return _Entry(os.getpid())

    start.wait(timeout=60)
    queue.put(context_store.load_or_build(Path(path), build).value)


@pytest.fixture
def holder(tmp_path):
    """A process of this host holding ``context_x.pkl.lock``: (the process, the lock)."""
    import multiprocessing

    fork = multiprocessing.get_context("fork")
    lock, ready = tmp_path / "context_x.pkl.lock", fork.Event()
    process = fork.Process(target=_hold_lock, args=(str(lock), ready))
    process.start()
    assert ready.wait(timeout=60)
    yield process, lock
    process.kill()
    process.join(timeout=60)


def test_a_wait_names_its_holder_then_gives_up_with_a_clear_error(tmp_path, holder, monkeypatch):
    import socket

    process, lock = holder
    monkeypatch.setattr(context_store, "WAIT_REPORT_S", 0.3)
    monkeypatch.setattr(context_store, "WAIT_LIMIT_S", 1.0)
    path = tmp_path / "context_x.pkl"
    with pytest.warns(UserWarning, match=rf"waiting for host {socket.gethostname()}, process {process.pid} to build"):
        with pytest.raises(context_store.ContextStoreError, match=rf"context_x.pkl.lock: still held by host .*, "
                                                                  rf"process {process.pid} after 1 s.*delete the lock"):
            context_store.load_or_build(path, lambda: pytest.fail("built while another process held the lock"))
    assert lock.exists() and not path.exists()


def test_two_processes_taking_over_a_dead_writers_lock_build_once(tmp_path, holder):
    """The writer is killed mid-build: its lock is released by the system, so of two processes
    that ask at the same moment exactly one builds, and both get its entry; no fresh lock is lost."""
    import multiprocessing

    process, lock = holder
    process.kill()
    process.join(timeout=60)
    assert lock.exists()  # what it left: a lock file naming a dead process
    fork = multiprocessing.get_context("fork")
    start, queue, builds = fork.Event(), fork.Queue(), tmp_path / "builds.txt"
    racers = [fork.Process(target=_race_for, args=(str(tmp_path / "context_x.pkl"), str(builds), start, queue))
              for _ in range(2)]
    for racer in racers:
        racer.start()
    start.set()
    values = [queue.get(timeout=120) for _ in racers]
    for racer in racers:
        racer.join(timeout=60)
        assert racer.exitcode == 0
    built_by = [int(line) for line in builds.read_text().split()]
    assert len(built_by) == 1 and values == built_by * 2
    assert not lock.exists()


@dataclasses.dataclass
class _Entry:
    """A stand-in for a context: a value, its baselines and where it is stored."""

    value: int
    baselines: dict = dataclasses.field(default_factory=dict)
    stored_at: object = None


def test_baselines_played_by_two_processes_are_merged_not_replaced(tmp_path, monkeypatch):
    """Each baseline has its own once-written file: a process that plays state 3 does not
    erase the state 5 another process stored, and a third finds both."""
    monkeypatch.setenv(context_store.CACHE_VARIABLE, str(tmp_path))
    monkeypatch.setattr(perf, "_CACHE", type(perf._CACHE)())
    model = robot_scene()
    context = perf.demo_context(SHORT, **SETTINGS)
    five = perf.baselines(context, model, [5], lead_in_s=0.05, accel_limit_scale=1.5, workers=1)[0]
    monkeypatch.setattr(perf, "_CACHE", type(perf._CACHE)())  # another process: state 3 only
    other = perf.demo_context(SHORT, **SETTINGS)
    three = perf.baselines(other, model, [3], lead_in_s=0.05, accel_limit_scale=1.5, workers=1)[0]
    monkeypatch.setattr(perf, "_CACHE", type(perf._CACHE)())
    third = perf.demo_context(SHORT, **SETTINGS)
    monkeypatch.setattr(perf, "Performance", lambda *a, **k: pytest.fail("a stored baseline was played again"))
    both = perf.baselines(third, model, [3, 5], lead_in_s=0.05, accel_limit_scale=1.5, workers=1)
    assert [b.clip_similarity for b in both] == [three.clip_similarity, five.clip_similarity]
    assert third.stored_at == context.stored_at and len(list(context.stored_at.with_suffix(".baselines").iterdir())) == 2


def test_the_key_holds_the_thread_settings_and_the_assets(tmp_path, monkeypatch):
    import shutil

    from percussion_gym import assets

    monkeypatch.setenv(context_store.CACHE_VARIABLE, str(tmp_path))
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    one = context_store.stored_path(("demo", 1.0))
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    assert context_store.stored_path(("demo", 1.0)) != one
    copy = tmp_path / "assets"
    shutil.copytree(assets.assets_dir(), copy)
    monkeypatch.setattr(assets, "assets_dir", lambda: copy)
    before = context_store.code_fingerprint.__wrapped__()
    scene = next(copy.rglob("*.xml"))
    scene.write_text(scene.read_text() + "\n<!-- another scene -->\n")
    assert context_store.code_fingerprint.__wrapped__() != before
