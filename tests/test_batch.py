"""Batch runs and sweeps: identical to single runs, in-process, on an executor and on Dask."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from hybridsim import SineMotion, nominal_config, simulate
from hybridsim.simulation.batch import apply_overrides, parameter_grid, simulate_batch, sweep
from hybridsim.app.cli import main
from hybridsim.errors import InputError

CONFIG = nominal_config()
MOTION = SineMotion(8e-3, 2.0)
OPTIONS = dict(duration_s=0.6, dt_s=2e-5, sample_hz=500.0)
SETS = parameter_grid({"fluid.viscosity_Pa_s": [0.1, 0.2], "model.stiffness_N_m": [1e6, 3.5e6], "fluid.yield_coeff_Pa": [800.0, 1200.0]})


def test_batch_is_bit_identical_to_single_runs():
    dampers = [apply_overrides(CONFIG, s).damper() for s in SETS]
    batch = simulate_batch(dampers, MOTION, 2.0, traces=True, **OPTIONS)
    for i in (0, 3, 7):
        single = simulate(dampers[i], MOTION, 2.0, **OPTIONS)
        assert batch.loop_area_J[i] == single.loop_area_J
        assert np.array_equal(batch.force[i], single.force)
        assert batch.peak_force_N[i] == single.peak_force_N
    assert np.all(batch.status == 0)
    # the parameters matter: different sets give different loops
    assert np.unique(batch.loop_area_J).size == len(SETS)


@pytest.mark.parametrize("threads", [1, 2, 3, 16])
def test_batch_split_over_threads_is_bit_identical_to_one_range(threads):
    # each thread runs a contiguous range of the sets (3 of 8: ranges of 3, 2 and 3; 16: one set each)
    dampers = [apply_overrides(CONFIG, s).damper() for s in SETS]
    one = simulate_batch(dampers, MOTION, 2.0, traces=True, threads=1, **OPTIONS)
    split = simulate_batch(dampers, MOTION, 2.0, traces=True, threads=threads, **OPTIONS)
    assert np.array_equal(one.force, split.force)
    assert np.array_equal(one.loop_area_J, split.loop_area_J)
    assert np.array_equal(one.steps, split.steps) and np.all(split.status == 0)


def test_batch_refuses_fewer_than_one_thread():
    with pytest.raises(InputError, match="threads"):
        simulate_batch([CONFIG.damper()], MOTION, 2.0, threads=0, **OPTIONS)


def test_batch_nrmse_against_a_target():
    dampers = [apply_overrides(CONFIG, s).damper() for s in SETS[:3]]
    target = simulate(dampers[1], MOTION, 2.0, **OPTIONS).force
    batch = simulate_batch(dampers, MOTION, 2.0, traces=True, target_force_N=target, **OPTIONS)
    expected = np.sqrt(np.mean((batch.force - target) ** 2, axis=1)) / np.sqrt(np.mean(target**2))
    np.testing.assert_allclose(batch.nrmse, expected, rtol=1e-12)
    assert batch.nrmse[1] == 0.0 and batch.nrmse[0] > 0.01


def test_sweep_on_an_executor_matches_in_process():
    local = sweep(CONFIG, MOTION, 2.0, SETS, **OPTIONS)
    with ThreadPoolExecutor(2) as pool:
        remote = sweep(CONFIG, MOTION, 2.0, SETS, executor=pool, chunk_size=3, **OPTIONS)
    assert np.array_equal(local.loop_area_J, remote.loop_area_J)
    assert np.array_equal(local.peak_force_N, remote.peak_force_N)


def test_sweep_on_a_dask_local_cluster_is_bit_identical():
    distributed = pytest.importorskip("dask.distributed")
    local = sweep(CONFIG, MOTION, 2.0, SETS, traces=True, **OPTIONS)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            remote = sweep(CONFIG, MOTION, 2.0, SETS, executor=client, chunk_size=2, traces=True, **OPTIONS)
            assert len(client.scheduler_info()["workers"]) == 2
    assert np.array_equal(local.loop_area_J, remote.loop_area_J)
    assert np.array_equal(local.force, remote.force)


def test_overrides_refuse_unknown_keys():
    with pytest.raises(InputError) as caught:
        apply_overrides(CONFIG, {"fluid.viscosity": 0.1})
    assert caught.value.key == "fluid.viscosity"


def test_sweep_command_writes_a_table(tmp_path):
    ranges = tmp_path / "ranges.toml"
    ranges.write_text('[job]\nduration_s = 0.5\ndt = 2e-5\n[ranges]\n"fluid.viscosity_Pa_s" = [0.1, 0.2, 0.3]\n'
                      '"model.stiffness_N_m" = { start = 1e6, stop = 3e6, num = 2 }\n')
    out = tmp_path / "table.csv"
    assert main(["sweep", str(ranges), "--out", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert lines[0] == "fluid.viscosity_Pa_s,model.stiffness_N_m,loop_area_J,dissipated_J,peak_force_N,status"
    assert len(lines) == 1 + 6
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    single = simulate(apply_overrides(CONFIG, {"fluid.viscosity_Pa_s": 0.3, "model.stiffness_N_m": 3e6}).damper(),
                      SineMotion(8e-3, 2.0), 2.0, duration_s=0.5, dt_s=2e-5)
    assert rows[-1, 2] == single.loop_area_J
    bad = tmp_path / "bad.toml"
    bad.write_text('[ranges]\n"fluid.viscosity_Pa_s" = "lots"\n')
    assert main(["sweep", str(bad), "--out", str(out)]) == 2


def test_sweep_names_the_set_whose_valve_falls_with_speed(tmp_path, capsys):
    # at a transition Reynolds number of 0.5 (u_c = 6.2 mm/s on the nominal rig) a loss of 0.6
    # makes chi fall with speed at 4 kV/mm; the loss-free set is fine.  Nothing is run.
    ranges = tmp_path / "ranges.toml"
    ranges.write_text('[job]\nfield_kv_mm = 4.0\nduration_s = 0.5\n[ranges]\n'
                      '"fluid.dyn_hedstrom_loss" = [0.0, 0.6]\n"fluid.dyn_hedstrom_re" = [0.5]\n')
    out = tmp_path / "table.csv"
    assert main(["sweep", str(ranges), "--out", str(out)]) == 2
    message = capsys.readouterr().err
    assert "fluid.dyn_hedstrom_loss" in message and "set 1 " in message and "not unique" in message
    assert "Traceback" not in message and not out.exists()


def test_one_specialisation_of_each_kernel_for_single_runs_batches_and_fits():
    # A second specialisation of the lock kernel (the batch once passed the literal 1 for
    # locate_events; the batch's sets are now Python calls of it) is a second full compilation on
    # a cold start.  In a fresh process: a single
    # run, a batch with and without traces and target, and a fit's batch at sample times.
    import subprocess
    import sys

    code = """
import numpy as np
from hybridsim import SineMotion, SampledMotion, nominal_config, simulate
from hybridsim.kernels.batch import squared_error_of
from hybridsim.kernels.lock import run_hooked_loop, run_lock_logic, run_seed_loop
from hybridsim.simulation.batch import forces_at_sample_times, simulate_batch
from hybridsim.model.inputs import FieldSchedule
damper = nominal_config().damper()
motion = SineMotion(8e-3, 2.0)
simulate(damper, motion, 2.0, duration_s=0.1, dt_s=1e-4, locate_events=True)
simulate(damper, motion, 2.0, duration_s=0.1, dt_s=1e-4, locate_events=False)
simulate_batch([damper, damper], motion, 2.0, duration_s=0.1, dt_s=1e-4, sample_hz=500.0)
result = simulate_batch([damper], motion, 2, duration_s=0.1, dt_s=1e-4, sample_hz=500.0, traces=True)
simulate_batch([damper], motion, 2.0, duration_s=0.1, dt_s=1e-4, sample_hz=500.0, target_force_N=result.force[0])
t = np.arange(200) / 1000.0
sampled = SampledMotion.from_samples(t, 8e-3 * np.sin(4 * np.pi * t))
forces_at_sample_times([damper], sampled, FieldSchedule.constant(2.0), sample_times_s=t, dt_s=2.5e-4)
print(len(run_seed_loop.signatures), len(squared_error_of.signatures), len(run_hooked_loop.signatures),
      len(run_lock_logic.signatures))
"""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    # one signature of the seed model's loop for every kind of call; the hooks' loop (and run_lock_logic,
    # which would compile both) never compiled for runs of the seed model
    assert run.stdout.split() == ["1", "1", "0", "0"], run.stdout + run.stderr


@pytest.mark.parametrize("n_tasks, threads, ranges_per_thread", [(1, 2, 1), (5, 2, 1), (8, 3, 1), (37, 2, 4), (3, 2, 4)])
def test_task_ranges_cover_every_task_once(n_tasks, threads, ranges_per_thread):
    from numba import njit

    from hybridsim.simulation.threads import run_in_ranges

    @njit(nogil=True)
    def count(first, end, hits):
        for task in range(first, end):
            hits[task] += 1

    hits = np.zeros(n_tasks, dtype=np.int64)
    run_in_ranges(count, n_tasks, (hits,), threads=threads, ranges_per_thread=ranges_per_thread)
    assert np.array_equal(hits, np.ones(n_tasks, dtype=np.int64))


def _child_batch(connection, dampers, options):
    connection.send(simulate_batch(dampers, MOTION, 2.0, threads=2, traces=True, **options).force)


def test_a_process_forked_after_a_batch_runs_its_own_batch():
    # the thread pools survive a fork as objects, not as threads: a child that reused them would wait
    # forever on its first batch (it did, with a process-pool sweep after a batch in the parent)
    import multiprocessing

    dampers = [apply_overrides(CONFIG, s).damper() for s in SETS[:4]]
    options = dict(duration_s=0.2, dt_s=2e-5, sample_hz=500.0)
    parent = simulate_batch(dampers, MOTION, 2.0, threads=2, traces=True, **options)
    context = multiprocessing.get_context("fork")
    receiver, sender = context.Pipe(duplex=False)
    child = context.Process(target=_child_batch, args=(sender, dampers, options))
    child.start()
    try:
        assert receiver.poll(60), "the forked child's batch did not finish in 60 s"
        assert np.array_equal(receiver.recv(), parent.force)
    finally:
        child.kill()
        child.join()


def test_a_range_that_raises_leaves_no_range_running():
    import threading
    import time

    from hybridsim.simulation.threads import run_in_ranges

    finished = []

    def kernel(first, end, marks):
        if first == 0:
            raise RuntimeError("the first range fails")
        time.sleep(0.2)
        finished.append((first, end, threading.current_thread().name))

    with pytest.raises(RuntimeError, match="first range"):
        run_in_ranges(kernel, 4, ([],), threads=2)
    # the other range had finished before the error reached the caller
    assert [(first, end) for first, end, _ in finished] == [(2, 4)]
