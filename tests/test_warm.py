"""The cold start's head start: the child's targets are the demo's own cache entries, the gate, the child's lifetime."""

import sys

import numpy as np
import pytest

from hybridsim import FieldSchedule, SineMotion, nominal_config
from hybridsim.app import warm
from hybridsim.kernels import lock
from hybridsim.simulation import methods

JIT_ON = hasattr(lock._step_loop, "overloads")


def _seed_job():
    return methods.prepare(nominal_config(), SineMotion(8e-3, 2.0), FieldSchedule.constant(2.0), method="lock",
                           duration_s=0.05, dt_s=1e-5)


def _loop_entries():
    """Signatures of the step loop in numba's cache index."""
    return [key[0] for key in lock._step_loop._cache._cache_file._load_index()]


def test_the_two_halves_are_the_lock_kernels_two_specialisations():
    # the lock kernel's own two specialisations (the seed model, and a hook on), then the trampolines
    seed = methods.simulate(nominal_config(), SineMotion(8e-3, 2.0), 2.0, duration_s=0.05, dt_s=1e-5)
    methods.simulate(nominal_config(), SineMotion(8e-3, 2.0), 2.0, duration_s=0.05, dt_s=1e-5,
                     effects={"seal_friction": {"friction_force_N": 50.0}})
    for trampoline in (lock.run_seed_loop, lock.run_hooked_loop):
        run, _ = methods._lock_run(_seed_job(), max_switches_per_step=8, locate_events=True, slots=None,
                                   kernel=trampoline)
        assert run[0] == 0
        # the hooks' half with every hook off runs the seed model through the general path's branches
        np.testing.assert_allclose(run[4][:, methods.layout.OUT_FORCE], seed.force, rtol=0.0,
                                   atol=1e-9 * np.max(np.abs(seed.force)))
    if JIT_ON:
        # whether compiled now or earlier under the same sources, each saved its call of the loop in the
        # loop's cache index: two entries mean the halves are the two run_lock_logic looks up (a
        # trampoline typed differently would have saved a third)
        entries = _loop_entries()
        assert len(entries) == 2
        assert sum(str(entry).startswith("(Literal[bool](False), Literal[bool](False),") for entry in entries) == 1


def test_the_childs_targets_run_and_report_their_stages():
    # what the child runs, in this process (the suite's cache is warm, so this loads rather than compiles)
    import io

    stream = io.StringIO()
    warm.compile_targets(stream=stream)
    assert stream.getvalue().split() == list(warm.STAGES)


def _child(code):
    return warm.HeadStart(warm.subprocess.Popen([sys.executable, "-c", code], stdout=warm.subprocess.PIPE, bufsize=0),
                          "test")


def test_waiting_for_a_stage():
    # two stages in one write: the second must not stay unseen in a buffer
    both = _child("import sys, time; sys.stdout.write('inverse\\nseed\\n'); sys.stdout.flush(); time.sleep(30)")
    assert both.wait_for("seed", timeout_s=20.0) and both.done == ["inverse", "seed"]
    assert both.finish(wait_s=0.1) != 0  # still sleeping: stopped
    silent = _child("import time; time.sleep(30)")
    assert not silent.wait_for("seed", timeout_s=0.3)
    silent.finish(wait_s=0.1)
    ended = _child("print('inverse')")  # ends without the stage: no wait for the timeout
    began = warm.time.monotonic()
    assert not ended.wait_for("seed", timeout_s=20.0)
    assert warm.time.monotonic() - began < 10.0 and ended.finish() == 0


def test_the_other_half_waits_for_the_child():
    child = _child("print('inverse'); print('seed')")
    assert child.compile_the_other_half(wait_s=20.0)
    assert child.finish() == 0


@pytest.mark.parametrize("environ, cached, idle, expected", [
    ({"HYBRIDSIM_WARM": "0"}, False, 2.0, False),
    ({"NUMBA_DISABLE_JIT": "1"}, False, 2.0, False),
    ({}, None, 2.0, False),           # no cache to fill
    ({}, True, 2.0, False),           # nothing left to compile
    ({}, False, 2.0, True),           # an idle two-core machine
    ({}, False, 1.6, False),          # another job holds most of the second core
    ({}, False, None, False),         # load unknown
    ({"HYBRIDSIM_WARM": "1"}, False, 0.1, True),
    ({"HYBRIDSIM_WARM": "1"}, True, 2.0, False),
])
def test_the_gate(environ, cached, idle, expected):
    go, reason = warm.decision(environ=environ, cached=cached, idle=idle)
    assert go is expected and reason


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc/stat")
def test_idle_cores_are_read_from_proc_stat():
    import os

    idle = warm.idle_cores(sample_s=0.05)
    assert idle is not None and 0.0 <= idle <= os.cpu_count() + 1e-9


def test_the_lock_kernels_cache_is_seen():
    cached = warm.lock_kernel_cached()
    if JIT_ON:
        assert cached is True  # this suite has run the lock kernel, so its cache index exists
    else:
        assert cached is None


def test_a_child_that_hangs_is_stopped_and_one_that_ends_is_reaped():
    forced = {"HYBRIDSIM_WARM": "1", "PATH": ""}
    sleeping = warm.HeadStart(warm.subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"]), "test")
    assert sleeping.finish(wait_s=0.2) != 0
    assert sleeping.process.poll() is not None
    # the gate reads the cache, which this suite has filled (or, without the JIT, has none): nothing starts
    assert warm.start(environ=forced, command=[sys.executable, "-c", "pass"]) is None
    quick = warm.HeadStart(warm.subprocess.Popen([sys.executable, "-c", "pass"]), "test")
    assert quick.finish() == 0


def test_start_never_raises(monkeypatch):
    monkeypatch.setattr(warm, "lock_kernel_cached", lambda: False)
    started = warm.start(environ={"HYBRIDSIM_WARM": "1"}, command=["/nonexistent/program"])
    assert started is None
    ended = warm.start(environ={"HYBRIDSIM_WARM": "1"}, command=[sys.executable, "-c", "pass"])
    assert ended is not None and ended.finish() == 0


def _save_two_signatures_at_once(cache_file, save, monkeypatch):
    """Two threads save entries "a" and "b" of one kernel, numba's index write slowed to widen its window."""
    import threading
    import time

    from numba.core import caching

    write_index = caching.IndexDataCacheFile._save_index

    def slow_write_index(self, overloads):
        time.sleep(0.2)
        write_index(self, overloads)

    monkeypatch.setattr(caching.IndexDataCacheFile, "_save_index", slow_write_index)
    threads = [threading.Thread(target=save, args=(cache_file, key, payload)) for key, payload in (("a", "A"), ("b", "B"))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return cache_file._load_index()


@pytest.mark.skipif(sys.platform.startswith("win"), reason="fcntl")
def test_saves_of_two_signatures_at_once_keep_both_entries(tmp_path, monkeypatch):
    from numba.core import caching

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    save = caching.IndexDataCacheFile.save
    assert save.serialised  # hybridsim wrapped numba's save when it was imported
    # numba's own save loses one of the two (both read the empty index, both take data file 1) ...
    unlocked = _save_two_signatures_at_once(caching.IndexDataCacheFile(str(tmp_path / "a"), "k-1.py311", "stamp"),
                                            save.unlocked, monkeypatch)
    assert len(unlocked) == 1
    # ... the locked save keeps both, each with its own data file
    cache_file = caching.IndexDataCacheFile(str(tmp_path / "b"), "k-1.py311", "stamp")
    locked = _save_two_signatures_at_once(cache_file, save, monkeypatch)
    assert set(locked) == {"a", "b"} and len(set(locked.values())) == 2
    assert cache_file.load("a") == "A" and cache_file.load("b") == "B"
