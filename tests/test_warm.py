"""The cold start's head start: the child's targets are the demo's own cache entries, the gate, the child's lifetime."""

import itertools
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from hybridsim import FieldSchedule, SineMotion, nominal_config
from hybridsim.app import warm
from hybridsim.kernels import lock
from hybridsim.simulation import methods

JIT_ON = hasattr(lock._seed_step_loop, "overloads")

#: Kernels only the hooks need: the seed model's loop must be built without a call to any of them.
HOOK_ONLY = ("general_step_start", "creep_piece", "inertia_piece", "solve_flow_general", "gas_corner",
             "parallel_force", "discovered_at_sample", "discovered_step_end", "temperature_after_step",
             "preyield_creep_speed", "lag_start_weight",
             "roots.position_residual", "roots.ROOT_BAND")  # the gas spring's band event

SEAL = {"seal_friction": {"friction_force_N": 50.0}}


def _seed_job():
    return methods.prepare(nominal_config(), SineMotion(8e-3, 2.0), FieldSchedule.constant(2.0), method="lock",
                           duration_s=0.05, dt_s=1e-5)


def _globals_after_pruning(loop):
    """Globals (and ``roots.<attribute>``) the loop's IR still refers to once numba's dead-branch pass has run."""
    from numba.core import ir, types
    from numba.core.analysis import dead_branch_prune
    from numba.core.compiler import run_frontend

    func_ir = run_frontend(loop.py_func)
    # run-time arguments (not literals): only the closure constant can prune
    dead_branch_prune(func_ir, (types.float64,) * loop.py_func.__code__.co_argcount)
    names = set()
    for block in func_ir.blocks.values():
        for statement in block.body:
            if not isinstance(statement, ir.Assign):
                continue
            value = statement.value
            if isinstance(value, ir.Global):
                names.add(value.name)
            elif isinstance(value, ir.Expr) and value.op == "getattr":
                owner = func_ir.get_definition(value.value)
                if isinstance(owner, ir.Global) and owner.name == "roots":
                    names.add(f"roots.{value.attr}")
    return names


@pytest.mark.skipif(not JIT_ON, reason="numba's pass, on the compiled loops' sources")
def test_the_seed_models_loop_is_built_without_the_hooks_code():
    # the pass numba runs before typing, on the loops' own IR: the closure constant prunes every hook's block
    seed, hooked = _globals_after_pruning(lock._seed_step_loop), _globals_after_pruning(lock._hooked_step_loop)
    assert set(HOOK_ONLY) <= hooked
    assert not set(HOOK_ONLY) & seed, set(HOOK_ONLY) & seed
    assert {"solve_flow_step", "unlock_time", "locked_force_end", "record_sample"} <= seed


def test_the_python_layer_calls_the_half_the_slots_need(monkeypatch):
    called = []
    for name in ("run_seed_loop", "run_hooked_loop"):
        kernel = getattr(lock, name)
        monkeypatch.setattr(lock, name, lambda *args, _kernel=kernel, _name=name: called.append(_name) or _kernel(*args))
    motion = SineMotion(8e-3, 2.0)
    seed = methods.simulate(nominal_config(), motion, 2.0, duration_s=0.05, dt_s=1e-5)
    with_friction = methods.simulate(nominal_config(), motion, 2.0, duration_s=0.05, dt_s=1e-5, effects=SEAL)
    zero_sized = methods.simulate(nominal_config(), motion, 2.0, duration_s=0.05, dt_s=1e-5,
                                  effects={"seal_friction": {"friction_force_N": 0.0}})
    # (a run calls its kernel again when its event log overflowed)
    assert [name for name, _ in itertools.groupby(called)] == ["run_seed_loop", "run_hooked_loop", "run_seed_loop"]
    np.testing.assert_array_equal(zero_sized.force, seed.force)  # an effect at zero size is the seed model
    assert np.max(np.abs(with_friction.force - seed.force)) > 10.0
    monkeypatch.undo()  # run_lock_logic must be compiled against the real kernels
    # run_lock_logic (one kernel, choosing inside numba) chooses as the Python layer does: the same forces to the bit
    for slots in (methods._SEED_SLOTS, _slots_of(SEAL)):
        job = _seed_job()
        chosen, _ = methods._lock_run(job, max_switches_per_step=8, locate_events=True, slots=slots)
        through_the_kernel, _ = methods._lock_run(job, max_switches_per_step=8, locate_events=True, slots=slots,
                                                  kernel=lock.run_lock_logic)
        np.testing.assert_array_equal(chosen[4], through_the_kernel[4])


def _slots_of(effects):
    from hybridsim.effects import assemble

    return assemble(effects, nominal_config().damper()).slots


def test_either_half_runs_the_seed_model():
    seed = methods.simulate(nominal_config(), SineMotion(8e-3, 2.0), 2.0, duration_s=0.05, dt_s=1e-5)
    for half in (lock.run_seed_loop, lock.run_hooked_loop):
        run, _ = methods._lock_run(_seed_job(), max_switches_per_step=8, locate_events=True, slots=None, kernel=half)
        assert run[0] == 0
        # the hooks' half with every hook off runs the seed model through the general path's branches
        np.testing.assert_allclose(run[4][:, methods.layout.OUT_FORCE], seed.force, rtol=0.0,
                                   atol=1e-9 * np.max(np.abs(seed.force)))
    if JIT_ON:
        # whether compiled now or earlier under the same sources, each trampoline saved its call of its loop
        # in the loops' shared cache index (numba keys a closure's entry by its cell contents): two entries,
        # one per loop, the seed model's with the literal False it is called with (a third would be a loop
        # compiled a second time)
        entries = lock._seed_step_loop._cache._cache_file._load_index()
        assert lock._hooked_step_loop._cache._cache_file._index_path == lock._seed_step_loop._cache._cache_file._index_path
        assert len(entries) == 2 and len({key[2][1] for key in entries}) == 2
        assert sum(str(key[0]).startswith("(Literal[bool](False), float64,") for key in entries) == 1


def _stage_pipe_child(code):
    """A child running ``code`` with ``fd`` bound to the write end of a stage pipe, as a HeadStart."""
    import os

    read_fd, write_fd = os.pipe()
    process = warm.subprocess.Popen([sys.executable, "-c", f"import os; fd = {write_fd}; {code}"], pass_fds=(write_fd,))
    os.close(write_fd)
    return warm.HeadStart(process, read_fd, "test")


def test_the_childs_program_runs_and_reports_the_hooks_loop():
    # the real child program, as start() runs it (the suite's cache is warm, so it loads rather than compiles)
    import os

    read_fd, write_fd = os.pipe()
    process = warm.subprocess.Popen(warm.child_argv(write_fd), pass_fds=(write_fd,), stdout=warm.subprocess.DEVNULL)
    os.close(write_fd)
    child = warm.HeadStart(process, read_fd, "test")
    assert child.wait_for_stage(timeout_s=120.0) and child.seen == warm.STAGE
    assert child.finish(wait_s=60.0) == 0


def test_waiting_for_the_stage():
    in_two_writes = _stage_pipe_child("import time; os.write(fd, b'ho'); time.sleep(0.2); os.write(fd, b'oks\\n'); time.sleep(30)")
    assert in_two_writes.wait_for_stage(timeout_s=20.0)
    assert in_two_writes.stop() != 0  # still sleeping: stopped
    silent = _stage_pipe_child("import time; time.sleep(30)")
    began = warm.time.monotonic()
    assert not silent.wait_for_stage(timeout_s=0.3)
    assert warm.time.monotonic() - began >= 0.3
    silent.stop()
    ended = _stage_pipe_child("pass")  # ends without the stage: no wait for the timeout
    began = warm.time.monotonic()
    assert not ended.wait_for_stage(timeout_s=20.0)
    assert warm.time.monotonic() - began < 10.0 and ended.finish() == 0


def test_the_child_compiles_the_hooks_loop_and_the_demo_waits_for_it(monkeypatch):
    import os

    halves = []
    monkeypatch.setattr(warm, "compile_half", halves.append)
    read_fd, write_fd = os.pipe()
    warm.compile_targets(write_fd)  # the child's side
    assert os.read(read_fd, 64) == warm.STAGE == b"hooks\n"
    os.close(read_fd)
    assert halves == ["hooks"]
    reported = _stage_pipe_child("os.write(fd, b'hooks\\n')")
    assert reported.wait_for_hooks(wait_s=20.0)  # the demo's side
    assert reported.finish() == 0
    assert reported.wait_for_hooks(wait_s=20.0)  # asked again: the answer stands, no read of a closed pipe
    # a child that never reports is waited for at most wait_s, then stopped
    silent = _stage_pipe_child("import time; time.sleep(30)")
    began = warm.time.monotonic()
    assert not silent.wait_for_hooks(wait_s=0.5)
    assert warm.time.monotonic() - began >= 0.5
    assert silent.process.returncode is not None and silent.process.returncode != 0
    began = warm.time.monotonic()
    assert not silent.wait_for_hooks(wait_s=20.0) and warm.time.monotonic() - began < 1.0  # stopped: no second wait


def test_the_demo_waits_for_the_hooks_loop_before_its_recording_set(monkeypatch, tmp_path):
    from hybridsim.app import demo

    order = []

    class Recorder:
        def wait_for_hooks(self):
            order.append("wait")

    def write_set(*args, **kwargs):
        order.append("write_set")
        raise RuntimeError("stop here")

    def compare(*args, **kwargs):
        order.append("compare")
        run = SimpleNamespace(loop_area_J=1.0, force=np.zeros(3), events=[], elapsed_s=1.0, steps=1)
        return SimpleNamespace(plot=lambda path: None, reference=run, lock=run, inverse=run, loop_area_rel_diff=0.0,
                               force_max_abs_diff_N=0.0)

    monkeypatch.setattr("hybridsim.synthetic.generator.write_set", write_set)
    monkeypatch.setattr("hybridsim.simulation.methods.compare", compare)
    monkeypatch.setattr("hybridsim.plots.plot_damper_functions", lambda damper, path: None)
    with pytest.raises(RuntimeError, match="stop here"):
        demo._run_demo(tmp_path, 0.0, Recorder())
    assert order == ["compare", "compare", "wait", "write_set"]


@pytest.mark.parametrize("environ, cached, idle, cpus, locked, expected", [
    ({"HYBRIDSIM_WARM": "0"}, False, 2.0, 2, True, False),
    ({"NUMBA_DISABLE_JIT": "1"}, False, 2.0, 2, True, False),
    ({}, None, 2.0, 2, True, False),          # no cache to fill
    ({}, True, 2.0, 2, True, False),          # nothing left to compile
    ({}, False, 2.0, 2, True, True),          # an idle two-core machine
    ({}, False, 1.6, 2, True, False),         # another job holds most of the second core
    ({}, False, None, 2, True, False),        # load unknown
    ({}, False, 2.0, 1, True, False),         # one CPU allowed (affinity or a cgroup quota)
    ({}, False, 2.0, 2, False, False),        # the cache saves are not locked (no fcntl)
    ({"HYBRIDSIM_WARM": "1"}, False, 0.1, 2, True, True),
    ({"HYBRIDSIM_WARM": "1"}, True, 2.0, 2, True, False),
    ({"HYBRIDSIM_WARM": "1"}, False, 2.0, 1, True, False),
])
def test_the_gate(environ, cached, idle, cpus, locked, expected):
    go, reason = warm.decision(environ=environ, cached=cached, idle=idle, cpus=cpus, locked=locked)
    assert go is expected and reason


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc/stat")
def test_idle_cores_and_usable_cpus_are_read():
    import os

    idle = warm.idle_cores(sample_s=0.05)
    assert idle is not None and 0.0 <= idle <= os.cpu_count() + 1e-9
    assert 1 <= warm.usable_cpus() <= os.cpu_count()


def test_the_hooks_loops_cache_is_seen():
    methods.simulate(nominal_config(), SineMotion(8e-3, 2.0), 2.0, duration_s=0.01, dt_s=1e-5, effects=SEAL)
    cached = warm.hooks_loop_cached()
    if JIT_ON:
        assert cached is True  # the hooks' loop has run, so its cache index exists
        # forced or not, nothing starts on a cache that holds it
        assert warm.start(environ={"HYBRIDSIM_WARM": "1"}, command=lambda fd: [sys.executable, "-c", "pass"]) is None
    else:
        assert cached is None


def test_start_never_raises(monkeypatch):
    monkeypatch.setattr(warm, "hooks_loop_cached", lambda: False)
    monkeypatch.setattr(warm, "usable_cpus", lambda: 2)
    assert warm.start(environ={"HYBRIDSIM_WARM": "1"}, command=lambda fd: ["/nonexistent/program"]) is None
    ended = warm.start(environ={"HYBRIDSIM_WARM": "1"}, command=lambda fd: [sys.executable, "-c", "pass"])
    if warm.decision(environ={"HYBRIDSIM_WARM": "1"})[0]:
        assert ended is not None and ended.finish() == 0
    else:  # no fcntl here: the gate refuses
        assert ended is None


def _save_two_signatures_at_once(cache_file, save, monkeypatch, *, rendezvous):
    """Two threads save entries "a" and "b" of one kernel; return the index after both.

    numba's index write is slowed to widen its window; with ``rendezvous`` both threads
    read the index before either writes (what two processes do by chance, made certain).
    """
    import threading
    import time

    from numba.core import caching

    write_index, read_index = caching.IndexDataCacheFile._save_index, caching.IndexDataCacheFile._load_index
    both_read = threading.Barrier(2, timeout=20.0)

    def slow_write_index(self, overloads):
        time.sleep(0.2)
        write_index(self, overloads)

    def read_index_together(self):
        overloads = read_index(self)
        both_read.wait()
        return overloads

    monkeypatch.setattr(caching.IndexDataCacheFile, "_save_index", slow_write_index)
    if rendezvous:
        monkeypatch.setattr(caching.IndexDataCacheFile, "_load_index", read_index_together)
    threads = [threading.Thread(target=save, args=(cache_file, key, payload)) for key, payload in (("a", "A"), ("b", "B"))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    monkeypatch.setattr(caching.IndexDataCacheFile, "_load_index", read_index)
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
                                            save.unlocked, monkeypatch, rendezvous=True)
    assert len(unlocked) == 1
    # ... the locked save keeps both, each with its own data file
    cache_file = caching.IndexDataCacheFile(str(tmp_path / "b"), "k-1.py311", "stamp")
    locked = _save_two_signatures_at_once(cache_file, save, monkeypatch, rendezvous=False)
    assert set(locked) == {"a", "b"} and len(set(locked.values())) == 2
    assert cache_file.load("a") == "A" and cache_file.load("b") == "B"


@pytest.mark.skipif(sys.platform.startswith("win"), reason="fcntl")
def test_a_lock_that_is_not_released_delays_a_save_only_so_long(tmp_path):
    # a process stopped while holding the lock must not stop every later save: the save goes ahead unlocked
    import fcntl

    from hybridsim import kernel_cache

    index_path = str(tmp_path / "k-1.py311.nbi")
    with open(f"{index_path}.lock", "a", encoding="ascii") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        began = warm.time.monotonic()
        with kernel_cache._index_locked(index_path, wait_s=0.3):
            waited = warm.time.monotonic() - began
    assert 0.3 <= waited < 10.0


def test_a_diagnosis_waits_for_the_hooks_loop_after_its_calibration(monkeypatch):
    from hybridsim.diagnosis import pipeline

    order = []

    class Stop(Exception):
        pass

    def locate(*args, **kwargs):
        order.append("locate")
        raise Stop

    monkeypatch.setattr(pipeline, "prepare_all", lambda recordings: recordings)
    monkeypatch.setattr(pipeline, "fit_recordings", lambda *args, **kwargs: order.append("calibration") or
                        SimpleNamespace(nrmse_fit=0.1, nrmse_holdout=0.1))
    monkeypatch.setattr(pipeline, "locate", locate)
    with pytest.raises(Stop):
        pipeline.diagnose([], nominal_config(), before_effects=lambda: order.append("wait"))
    assert order == ["calibration", "wait", "locate"]


def test_the_diagnose_command_hands_the_wait_to_the_diagnosis(monkeypatch, tmp_path):
    from hybridsim.app import cli

    seen = []

    class Started:
        def wait_for_hooks(self):
            seen.append("waited")

        def stop(self):
            seen.append("stopped")

        def finish(self):
            seen.append("finished")

    class Stop(Exception):
        pass

    def diagnose(*args, before_effects=None, **kwargs):
        before_effects()
        raise Stop

    monkeypatch.setattr(warm, "start", lambda environ=None, report=None: Started())
    monkeypatch.setattr("hybridsim.diagnosis.pipeline.diagnose", diagnose)
    monkeypatch.setattr(cli, "_read_set_and_output", lambda args: (None, [], tmp_path))
    args = SimpleNamespace(peers="none", rounds=1, directory=tmp_path, quiet=True, stage=lambda text: None)
    with pytest.raises(Stop):
        cli._command_diagnose(args)
    assert seen == ["waited", "stopped"]  # the failure stops the child at once
    seen.clear()
    with warm.head_start() as started:
        started.wait_for_hooks()
    assert seen == ["waited", "finished"]  # a block that ends waits for the child


def test_a_first_run_says_why_it_takes_long(monkeypatch):
    lines = []
    monkeypatch.setattr(warm, "hooks_loop_cached", lambda: False)
    monkeypatch.setattr(warm, "usable_cpus", lambda: 1)
    assert warm.start(environ={"HYBRIDSIM_WARM": "1"}, report=lines.append) is None
    assert lines == ["numba compiles the kernels on this first run, on one core (1 CPU usable)"]
    lines.clear()
    monkeypatch.setattr(warm, "usable_cpus", lambda: 2)
    started = warm.start(environ={"HYBRIDSIM_WARM": "1"}, command=lambda fd: [sys.executable, "-c", "pass"],
                         report=lines.append)
    if started is not None:  # (no fcntl here: the gate refuses, and says why)
        assert started.finish() == 0
        assert lines == ["numba compiles the kernels on this first run; a second process takes the hooks' loop "
                         "meanwhile (HYBRIDSIM_WARM=1)"]
    lines.clear()
    monkeypatch.setattr(warm, "hooks_loop_cached", lambda: True)  # a filled cache: nothing to say
    assert warm.start(environ={}, report=lines.append) is None and lines == []


def test_a_wait_that_begins_is_told_and_an_interrupt_is_passed_on():
    import time

    lines = []
    ready = _stage_pipe_child("os.write(fd, b'hooks\\n'); import time; time.sleep(30)")
    ready.report = lines.append
    deadline = time.monotonic() + 20.0
    while _stage_pending(ready, deadline):
        pass
    assert ready.wait_for_hooks(wait_s=20.0) and lines == []  # already there: no wait, nothing said
    assert ready.stop() != 0
    silent = _stage_pipe_child("import time; time.sleep(30)")
    silent.report = lines.append
    assert not silent.wait_for_hooks(wait_s=1.0)
    assert lines == ["waiting for the second process's hooks' loop (at most 1 s)"]
    # Ctrl-C while the end of a run waits for the child: the child is stopped and the interrupt goes on
    sleeping = _stage_pipe_child("import time; time.sleep(30)")
    real_wait = sleeping.process.wait

    def interrupted(timeout=None):
        if timeout:
            raise KeyboardInterrupt
        return real_wait()

    sleeping.process.wait = interrupted
    with pytest.raises(KeyboardInterrupt):
        sleeping.finish(wait_s=5.0)
    assert sleeping.process.returncode is not None and sleeping.stage_fd == -1


def _stage_pending(child, deadline):
    """True while the child's stage has not yet reached its pipe (polled without consuming it) and time is left."""
    import select
    import time

    return not select.select([child.stage_fd], [], [], 0.05)[0] and time.monotonic() < deadline
