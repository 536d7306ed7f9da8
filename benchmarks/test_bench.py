"""Performance figures (pytest-benchmark): not pass/fail tests.

Run:  python -m pytest benchmarks --benchmark-only -s

Every comparison is measured in one run, ours beside the peer's, and printed as a ratio.
"""

import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

from hybridsim import FieldSchedule, SineMotion, nominal_config, simulate
from hybridsim.kernels import inverse as inverse_kernel
from hybridsim.kernels import layout
from hybridsim.kernels import lock as lock_kernel
from hybridsim.simulation.batch import simulate_batch
from hybridsim.simulation.job import prepare
from peer_scipy import peer_loop_area

CONFIG = nominal_config()
DAMPER = CONFIG.damper()
MOTION = SineMotion(8e-3, 2.0)
FIGURES = {}


def _pedantic(benchmark, function, *, rounds, warmup_rounds=0, setup=None):
    """``benchmark.pedantic`` and the best time of a round, s -- also under ``--benchmark-disable``,
    where pytest-benchmark calls ``function`` once and keeps no statistics (then: that call's time).
    ``setup`` runs before each round, untimed."""
    started = time.perf_counter()
    value = benchmark.pedantic(function, rounds=rounds, iterations=1, warmup_rounds=warmup_rounds, setup=setup)
    elapsed = time.perf_counter() - started
    stats = getattr(benchmark, "stats", None)
    return value, (stats.stats.min if stats is not None else elapsed)


def _kernel_call(method, dt=1e-5):
    """A prepared benchmark job (2 Hz, 8 mm, 2 kV/mm, 1 s) and a closure calling the kernel only."""
    job = prepare(CONFIG, MOTION, 2.0, duration_s=1.0, dt_s=dt, method=method)
    code, params, tt, xx, vv, aa = MOTION.kernel_arguments()
    out = np.zeros((job.sample_times.size, layout.N_OUT))
    events = np.zeros((64, layout.N_EVENT))
    summary = np.zeros(layout.N_SUMMARY)
    slots = np.zeros(layout.N_SLOTS)  # the seed model: every hook off
    d = DAMPER
    if method == "lock":
        def call():
            return lock_kernel.run_lock_logic(job.t_start, job.dt, code, params, tt, xx, vv, aa, job.stop_t, job.stop_code,
                                              job.stop_yield_force, job.stop_damping, job.yield_force_initial,
                                              d.damping_N_s_m, d.stiffness_N_m,
                                              d.mass_kg, 0.0, math.inf, 0.0, 8, 1, slots, out, events,
                                              summary)
    else:
        table = np.zeros((2, 2))

        def call():
            return inverse_kernel.run_inverse(job.t_start, job.dt, code, params, tt, xx, vv, aa, job.stop_t, job.stop_code,
                                              job.stop_yield_force, job.stop_control, job.yield_force_initial,
                                              job.control_initial, d.damping_N_s_m, d.stiffness_N_m, d.mass_kg, 0.0, math.inf,
                                              0, 1.0, 1.0, table, 0.0, out, events, summary)
    call()  # compile / load outside the timed part
    return call


@pytest.mark.parametrize("method", ["lock", "inverse"])
def test_ns_per_step(benchmark, method):
    call = _kernel_call(method)
    (status, _, steps, _), best = _pedantic(benchmark, call, rounds=15, warmup_rounds=2)
    assert status == 0
    ns = best / steps * 1e9
    benchmark.extra_info["ns_per_step_min"] = ns
    FIGURES[f"technique {1 if method == 'lock' else 2} ns/step (min)"] = ns
    print(f"\n{method}: {ns:.1f} ns per step (min of 15), {steps} steps")


#: The C peer's builds: the plain ``-O3`` of issue 16, and the one that compiles what numba's JIT does
#: (the host's instruction set; no errno from libm and no trapping floating point, LLVM's defaults).
C_BUILDS = {"-O3": ["-O3"], "-O3 native": ["-O3", "-march=native", "-fno-math-errno", "-fno-trapping-math"]}


def test_seed_path_beside_a_plain_c_build(benchmark, tmp_path):
    """Technique 1's seed path against ``seed_path.c``, the same step in plain C, on the benchmark job.

    The C program must give the kernel's forces (to 1e-12 of the peak: the same arithmetic, the
    events located by the same residuals) before its time means anything; then the kernel and
    each build run in turns, three rounds of 15, and the best of each is kept.
    """
    import shutil

    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler on this machine")
    source = os.path.join(os.path.dirname(__file__), "seed_path.c")
    d = DAMPER
    job = [8e-3, 2.0 * math.pi * 2.0, d.stiffness_N_m, d.damping_N_s_m, d.mass_kg, float(d.yield_force(2.0)), 1e-5,
           100000, 100]
    kernel_forces = simulate(CONFIG, MOTION, 2.0, duration_s=1.0, dt_s=1e-5, sample_hz=1000.0).force
    binaries = {}
    for name, flags in C_BUILDS.items():
        binary = tmp_path / f"seed_path_{len(binaries)}"
        subprocess.run([compiler, *flags, "-o", str(binary), source, "-lm"], check=True)
        binaries[name] = binary
    call = _kernel_call("lock")
    best = {name: math.inf for name in ["numba", *binaries]}

    def one_round():
        for name, binary in binaries.items():
            forces = tmp_path / "forces.txt"
            line = subprocess.run([str(binary), *map(repr, job), "15", str(forces)], check=True, capture_output=True,
                                  text=True).stdout
            best[name] = min(best[name], float(line.split()[0]))
            c_forces = np.loadtxt(forces)
            assert np.max(np.abs(c_forces - kernel_forces)) <= 1e-12 * np.max(np.abs(kernel_forces))
        for _ in range(15):
            started = time.perf_counter()
            status, _, steps, _ = call()
            best["numba"] = min(best["numba"], (time.perf_counter() - started) / steps * 1e9)
            assert status == 0

    _pedantic(benchmark, one_round, rounds=3)
    for name in binaries:
        FIGURES[f"seed path: numba / C {name} (ns/step {best['numba']:.1f} / {best[name]:.1f})"] = best["numba"] / best[name]
    print("\nseed path ns/step: " + ", ".join(f"{name} {value:.1f}" for name, value in best.items()))


def _best_time(function, repeat=5):
    best = math.inf
    for _ in range(repeat):
        started = time.perf_counter()
        value = function()
        best = min(best, time.perf_counter() - started)
    return best, value


JOBS = {
    "constant field (2 Hz, 2 kV/mm)": (2.0, FieldSchedule.constant(2.0)),
    "field switching (4 Hz, 0 <-> 4 kV/mm each half cycle)": (4.0, FieldSchedule.square_wave(4.0, 0.0, 4.0, 1.0, cycles_on=0.5, cycles_off=0.5)),
}


@pytest.mark.parametrize("job_name", list(JOBS))
def test_whole_job_against_scipy(benchmark, job_name):
    frequency, schedule = JOBS[job_name]
    motion = SineMotion(8e-3, frequency)
    truth = simulate(CONFIG, motion, schedule, method="reference", duration_s=1.0, reference_rtol=1e-12).loop_area_J
    accuracy = 1e-4
    # Two selection rules, each applied to both sides alike:
    #   "first"  -- the issue's: our coarsest step / the peer's loosest rtol that meets the accuracy;
    #   "robust" -- the coarsest step / loosest rtol from which on *every* finer one meets it (the
    #               error is not monotone -- event phases shift -- so "first" can pick a lucky setting).
    # Ours: technique 1, steps from the largest allowed (50 per period) down in 4 % decrements; the
    # same job as the peer's -- the loop area of the last cycle -- so only the end state is sampled.
    job = dict(duration_s=1.0, sample_times_s=[1.0])
    steps = 1.0 / (50 * frequency) * 0.96 ** np.arange(200)
    steps = steps[steps >= 1e-5]
    meets = np.array([abs(simulate(CONFIG, motion, schedule, dt_s=dt, **job).loop_area_J / truth - 1) <= accuracy for dt in steps])
    if not meets[-1]:
        pytest.fail(f"no step down to {steps[-1]:g} s meets {accuracy:g}")
    failing = np.flatnonzero(~meets)
    choice = {"first": float(steps[np.flatnonzero(meets)[0]]),
              "robust": float(steps[failing[-1] + 1] if failing.size else steps[0])}
    ours = {}
    for rule, dt in choice.items():
        run = lambda dt=dt: simulate(CONFIG, motion, schedule, dt_s=dt, **job)  # noqa: E731
        if rule == "first":
            result, best = _pedantic(benchmark, run, rounds=20, warmup_rounds=2)
            ours[rule] = (best, dt, abs(result.loop_area_J / truth - 1))
        else:
            elapsed, result = _best_time(run, repeat=20)
            ours[rule] = (elapsed, dt, abs(result.loop_area_J / truth - 1))
    # the peer: best of RK45, LSODA, Radau under each rule
    tolerances = (1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 1e-8, 1e-9)
    peers = {"first": {}, "robust": {}}
    for method in ("RK45", "LSODA", "Radau"):
        runs = [peer_loop_area(DAMPER, 8e-3, frequency, schedule.times_s, schedule.values, 1.0, method=method, rtol=rtol)
                for rtol in tolerances]
        ok = [abs(area / truth - 1) <= accuracy for area, _ in runs]
        if not ok[-1]:
            continue
        picks = {"first": ok.index(True), "robust": max((i for i, good in enumerate(ok) if not good), default=-1) + 1}
        for rule, index in picks.items():
            rtol = tolerances[index]
            elapsed, _ = _best_time(lambda: peer_loop_area(DAMPER, 8e-3, frequency, schedule.times_s, schedule.values,
                                                           1.0, method=method, rtol=rtol), repeat=3)
            peers[rule][method] = (elapsed, rtol, runs[index][1], abs(runs[index][0] / truth - 1))
    print(f"\n{job_name}: truth {truth:.9g} J (reference rtol 1e-12)")
    for rule in ("first", "robust"):
        best_method = min(peers[rule], key=lambda name: peers[rule][name][0])
        peer_time = peers[rule][best_method][0]
        elapsed, dt, error = ours[rule]
        ratio = peer_time / elapsed
        benchmark.extra_info.update({f"{rule}_ours_dt": dt, f"{rule}_ours_s": elapsed, f"{rule}_peer": best_method,
                                     f"{rule}_peer_rtol": peers[rule][best_method][1], f"{rule}_peer_s": peer_time,
                                     f"{rule}_ratio": ratio})
        FIGURES[f"{job_name}: scipy / hybridsim ({rule} setting)"] = ratio
        print(f"  rule '{rule}': hybridsim technique 1 at dt {dt:.4g} s: whole job {elapsed * 1e3:.3f} ms, error {error:.1e}")
        for name, (peer_elapsed, rtol, nfev, peer_error) in peers[rule].items():
            print(f"    scipy {name:5s}: rtol {rtol:g}, {peer_elapsed * 1e3:.1f} ms, {nfev} RHS calls, error {peer_error:.1e}")
        print(f"    ratio (best scipy {best_method} / hybridsim): {ratio:.0f}x")


@pytest.mark.parametrize("threads", [1, 2])
def test_batch_throughput(benchmark, threads):
    dampers = [DAMPER.replace(damping_N_s_m=DAMPER.damping_N_s_m * (0.5 + 0.02 * i)) for i in range(32)]
    simulate_batch(dampers[:2], MOTION, 2.0, duration_s=1.0, dt_s=1e-5)
    result, best = _pedantic(benchmark, lambda: simulate_batch(dampers, MOTION, 2.0, duration_s=1.0, dt_s=1e-5,
                                                               threads=threads), rounds=5, warmup_rounds=1)
    throughput = len(dampers) / best
    benchmark.extra_info["sets_per_s"] = throughput
    FIGURES[f"batch sets/s on {threads} thread(s)"] = throughput
    print(f"\nbatch on {threads} thread(s): {throughput:.1f} sets/s (32 sets x 1e5 steps), kernel {result.elapsed_s:.3f} s")
    if threads == 2 and "batch sets/s on 1 thread(s)" in FIGURES:
        scale = throughput / FIGURES["batch sets/s on 1 thread(s)"]
        FIGURES["batch speed-up 2 threads / 1 thread"] = scale
        print(f"  speed-up 2 threads / 1 thread: {scale:.2f}x")


def test_startup_cold_and_warm(benchmark):
    """Wall time of `hybridsim simulate` with an empty numba cache (cold) and a filled one (warm)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        command = [sys.executable, "-m", "hybridsim", "simulate", "--duration-s", "1", "--dt", "1e-5"]

        def once():
            started = time.perf_counter()
            subprocess.run(command, env=env, check=True, capture_output=True)
            return time.perf_counter() - started

        cold = once()
        _, warm = _pedantic(benchmark, once, rounds=3)
    benchmark.extra_info.update(cold_s=cold, warm_s=warm)
    FIGURES["hybridsim simulate, cold cache (s)"] = cold
    FIGURES["hybridsim simulate, warm cache (s)"] = warm
    print(f"\nhybridsim simulate: cold numba cache {cold:.2f} s, warm {warm:.2f} s (wall, including Python start-up)")


#: fluid_inertia's second form: the generator's 2 kg behind a joint holding 0.4 of the locked compliance
JOINT = {"fluid_inertia": {"fluid_mass_kg": 2.0, "joint_compliance_share": 0.4}}


@pytest.mark.parametrize("name", ["none", "fluid_inertia", "fluid_inertia_behind_a_joint", "seal_friction",
                                  "entrained_air", "thermal_drift", "field_lag", "flow_yield_loss", "channel_skew"])
def test_ns_per_step_with_each_extension(benchmark, name):
    """Technique 1 per-step cost with one candidate effect switched on (2 Hz, 2 kV/mm, dt 1e-5, 1 s).

    The ratio to the seed path is taken from runs of the two alternated in this test (the least of
    each over the rounds): the machine's speed drifts between tests by more than the ratios differ.
    """
    from hybridsim import effects as catalogue

    effects = JOINT if name == "fluid_inertia_behind_a_joint" else None if name == "none" else {
        name: catalogue.get(name).generator}

    def job(chosen):
        return lambda: simulate(CONFIG, MOTION, 2.0, duration_s=1.0, dt_s=1e-5, sample_hz=1000.0, effects=chosen)

    seed_path = job(None)
    seed_path()
    seed_per_step = []

    def seed_path_beside():
        # before each timed round of the effect, outside pytest-benchmark's own timing
        result = seed_path()
        seed_per_step.append(result.elapsed_s / result.steps)

    ns = _ns_per_step(benchmark, job(effects), rounds=7, setup=seed_path_beside)
    ratio = ns / (min(seed_per_step) * 1e9)
    FIGURES[f"technique 1 with {name}: ns/step"] = ns
    FIGURES[f"technique 1 with {name}: x the seed path beside it"] = ratio
    print(f"\n{name}: {ns:.0f} ns per step, {ratio:.2f}x the seed path run beside it ({min(seed_per_step) * 1e9:.0f} ns)")


def _ns_per_step(benchmark, run, *, rounds=3, setup=None):
    """The kernel's ns per step of ``run`` (a ``simulate`` call; its ``elapsed_s`` is the wall time around
    the kernel call), compiled first: the least over ``rounds`` rounds (one under ``--benchmark-disable``).
    ``setup`` runs before each round, untimed."""
    run()
    per_step = []

    def timed():
        result = run()
        per_step.append(result.elapsed_s / result.steps)
        return result

    _pedantic(benchmark, timed, rounds=rounds, setup=setup)
    ns = min(per_step) * 1e9
    benchmark.extra_info["ns_per_step"] = ns
    return ns


@pytest.mark.parametrize("motion_kind", ["sine", "recorded"])
def test_ns_per_step_on_recorded_motion(benchmark, motion_kind):
    """Technique 1 as a fit runs it: a 10 s recording at 1 kHz, dt 2.5e-4 s, the force at every sample.

    ``recorded`` is the same 2 Hz sine given as samples (a :class:`SampledMotion`, interpolated each
    step, evenly spaced: the search's guess is always right); ``sine`` the analytic motion beside
    it, in the same run, so that the two figures' ratio is what reading the motion from a table
    costs.
    """
    from hybridsim.model.inputs import SampledMotion

    t = np.arange(10001) / 1000.0
    x, v, a = MOTION.evaluate(t)
    motion = MOTION if motion_kind == "sine" else SampledMotion.exact(t, x, v, a)
    ns = _ns_per_step(benchmark, lambda: simulate(CONFIG, motion, 2.0, duration_s=10.0, dt_s=2.5e-4, sample_hz=1000.0))
    FIGURES[f"technique 1 on {motion_kind} motion, 1 kHz samples, dt 2.5e-4: ns/step"] = ns
    print(f"\n{motion_kind} motion at a fit's step: {ns:.0f} ns per step")


def test_end_to_end_fit_of_the_shipped_mr_set(benchmark):
    """`hybridsim fit` work on the nine shipped MR recordings (lumped defaults): wall time."""
    from pathlib import Path

    from hybridsim.fitting.calibration import fit_recordings
    from hybridsim.model.config import load_config
    from hybridsim.fitting.recordings import read_recording_set

    data = Path(__file__).parent.parent / "hybridsim" / "data"
    config = load_config(data / "mr_lumped_default.toml")
    recordings = read_recording_set(data / "mr_damper_utfsm", config=config)
    result, best = _pedantic(benchmark, lambda: fit_recordings(recordings, config), rounds=1)
    FIGURES["fit of the 9 shipped MR recordings (s)"] = best
    print(f"\nfit: {best:.1f} s, NRMSE fit {result.nrmse_fit:.4f}, hold-out {result.nrmse_holdout:.4f}")


def test_diagnosis_of_a_synthetic_set(benchmark, tmp_path):
    """A full diagnosis of an 11-recording synthetic set (seal friction concealed): wall time."""
    from hybridsim.model.config import load_config
    from hybridsim.diagnosis.pipeline import diagnose
    from hybridsim.fitting.recordings import read_recording_set
    from hybridsim.synthetic.generator import write_set

    write_set("seal_friction", 0, tmp_path / "set")
    config = load_config(tmp_path / "set" / "config.toml")
    recordings = read_recording_set(tmp_path / "set", config=config)
    result, best = _pedantic(benchmark, lambda: diagnose(recordings, config), rounds=1)
    FIGURES["diagnosis of an 11-recording set (s)"] = best
    print(f"\ndiagnosis: {best:.1f} s, {result.verdict}")


def test_zz_print_figures():  # last in the file: pytest runs in file order
    print("\n\nfigures of this run:")
    for name, value in FIGURES.items():
        print(f"  {name}: {value:.4g}")
