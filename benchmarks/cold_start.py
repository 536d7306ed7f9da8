"""Where ``hybridsim demo`` spends its time: imports, numba compilation per kernel, the demo's phases.

Run from the repository root (a fresh ``NUMBA_CACHE_DIR`` gives the cold start)::

    NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/cold_start.py --out /tmp/demo-cold
    python benchmarks/cold_start.py --out /tmp/demo-warm        # warm: the cache of the run before

It wraps numba's ``Dispatcher.compile`` (time spent in each kernel's compilation
or cache load, its own time without the kernels it compiles inside, and whether
the cache answered) and a few of the package's functions (the demo's phases,
and the parallel batch calls with the parameter sets they ran), then prints a
table.  Nothing of the package is changed; the demo's output is printed as usual.
Each time is given as wall-clock seconds and as CPU seconds of this process (all
its threads): on a shared machine the wall time stretches with the load, the CPU
time much less, so compare CPU times, counts and ratios between runs.
"""

from __future__ import annotations

import argparse
import collections
import functools
import json
import os
import sys
import time

STARTED = time.perf_counter()
STARTED_CPU = time.process_time()


class Recorder:
    """Phase stack, per-phase wall time and the compilations seen in each phase."""

    def __init__(self):
        self.stack = ["imports"]
        self.phase_s = collections.Counter()
        self.phase_cpu_s = collections.Counter()
        self.phase_calls = collections.Counter()
        self.compiles = []        # (kernel, signature, own_s, total_s, from_cache, phase)
        self.compile_stack = []
        self.batch_calls = collections.Counter()
        self.batch_sets = collections.Counter()
        self.batch_steps = collections.Counter()

    @property
    def phase(self):
        return " > ".join(self.stack)


RECORD = Recorder()


def _install_numba_hooks():
    from numba.core import caching, dispatcher

    original_compile = dispatcher.Dispatcher.compile
    original_load = caching.Cache.load_overload
    hit = {}

    def load_overload(self, sig, target_context):
        data = original_load(self, sig, target_context)
        hit["last"] = data is not None
        return data

    def compile(self, sig):
        before = len(self.overloads)
        hit["last"] = None
        started = time.process_time()
        RECORD.compile_stack.append(0.0)
        try:
            return original_compile(self, sig)
        finally:
            inner = RECORD.compile_stack.pop()
            total = time.process_time() - started
            if RECORD.compile_stack:
                RECORD.compile_stack[-1] += total
            if len(self.overloads) > before:
                name = f"{self.py_func.__module__}.{self.py_func.__qualname__}"
                RECORD.compiles.append((name, str(sig), total - inner, total, bool(hit.get("last")), RECORD.phase))

    caching.Cache.load_overload = load_overload
    dispatcher.Dispatcher.compile = compile


def _phase(name, function):
    @functools.wraps(function)
    def wrapped(*args, **kwargs):
        RECORD.stack.append(name)
        started, started_cpu = time.perf_counter(), time.process_time()
        try:
            return function(*args, **kwargs)
        finally:
            RECORD.phase_s[RECORD.phase] += time.perf_counter() - started
            RECORD.phase_cpu_s[RECORD.phase] += time.process_time() - started_cpu
            RECORD.phase_calls[RECORD.phase] += 1
            RECORD.stack.pop()
    return wrapped


def _wrap(module, attribute, name):
    setattr(module, attribute, _phase(name, getattr(module, attribute)))


def _install_phase_hooks():
    import hybridsim.diagnosis.pipeline as pipeline
    import hybridsim.diagnosis.select as select
    import hybridsim.fitting.recordings as recordings
    import hybridsim.plots as plots
    import hybridsim.simulation.batch as batch
    import hybridsim.simulation.methods as methods
    import hybridsim.synthetic.generator as generator

    _wrap(plots, "plot_damper_functions", "figure fig10")
    _wrap(methods, "compare", "techniques (compare)")
    _wrap(methods, "run_reference", "reference")
    _wrap(methods, "_run_kernel", "technique kernel")
    _wrap(generator, "write_set", "recording set (generator)")
    _wrap(recordings, "read_recording_set", "read recordings")
    _wrap(pipeline, "diagnose", "diagnosis")
    _wrap(pipeline, "fit_recordings", "calibration (baseline)")
    _wrap(pipeline, "locate", "locate")
    _wrap(pipeline, "rank", "rank")
    _wrap(pipeline, "write_report", "report")
    select.Selection.forward = _phase("select forward", select.Selection.forward)
    select.Selection.backward = _phase("select backward", select.Selection.backward)
    refit = select.Refit.__call__

    def named_refit(self, effects, start, **options):
        return _phase("refit with " + "+".join(effects), refit)(self, effects, start, **options)

    select.Refit.__call__ = named_refit

    import threading

    original = batch.run_lock_batch
    counting = threading.Lock()

    def run_lock_batch(first_set, end_set, *args):
        # called once per range of sets, from several threads: each call counts its own rows
        result = original(first_set, end_set, *args)
        phase = RECORD.phase
        with counting:
            RECORD.batch_calls[phase] += first_set == 0  # one batch: the range that starts it
            RECORD.batch_sets[phase] += end_set - first_set
            RECORD.batch_steps[phase] += int(args[-1][first_set:end_set].sum())  # steps[], written by this call
        return result

    batch.run_lock_batch = run_lock_batch


def _table(rows, header):
    widths = [max(len(str(r[i])) for r in rows + [header]) for i in range(len(header))]
    line = lambda r: "  ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w) for i, (c, w) in enumerate(zip(r, widths)))  # noqa: E731
    return "\n".join([line(header), line(["-" * w for w in widths])] + [line(r) for r in rows])


def report(total_s, import_s, total_cpu_s, import_cpu_s):
    out = [f"total {total_s:.1f} s wall, {total_cpu_s:.1f} s CPU; imports (package, numpy, scipy, numba, ...) "
           f"{import_s:.1f} s wall, {import_cpu_s:.1f} s CPU"]
    phases = sorted(RECORD.phase_s.items(), key=lambda item: item[0])
    out.append("\nphases (inclusive; 'a > b' is b inside a; share of the total CPU time)")
    out.append(_table([[p, RECORD.phase_calls[p], f"{s:.1f}", f"{RECORD.phase_cpu_s[p]:.1f}",
                        f"{RECORD.phase_cpu_s[p] / total_cpu_s:.0%}"] for p, s in phases],
                      ["phase", "calls", "wall s", "CPU s", "share"]))
    by_kernel = collections.defaultdict(lambda: [0, 0, 0.0, 0.0])
    for name, sig, own, _, cached, _phase_name in RECORD.compiles:
        entry = by_kernel[name]
        entry[0] += 1
        entry[1] += int(cached)
        entry[2] += own
    compile_total = sum(c[2] for c in RECORD.compiles)
    out.append(f"\nnumba: {len(RECORD.compiles)} specialisations of {len(by_kernel)} kernels, "
               f"{sum(1 for c in RECORD.compiles if c[4])} from the cache; {compile_total:.1f} s CPU own time "
               f"({compile_total / total_cpu_s:.0%} of the total CPU time)")
    out.append(_table([[n, e[0], e[1], f"{e[2]:.2f}"] for n, e in sorted(by_kernel.items(), key=lambda kv: -kv[1][2])],
                      ["kernel", "specialisations", "from cache", "own CPU s"]))
    multiple = {n: [c[1] for c in RECORD.compiles if c[0] == n] for n, e in by_kernel.items() if e[0] > 1}
    for name, sigs in multiple.items():
        out.append(f"  {name}: " + " | ".join(sigs))
    by_phase = collections.Counter()
    for c in RECORD.compiles:
        by_phase[c[5]] += c[2]
    out.append("\ncompilation own CPU time by phase")
    out.append(_table([[p, f"{s:.1f}"] for p, s in sorted(by_phase.items(), key=lambda kv: -kv[1])], ["phase", "CPU s"]))
    out.append("\nparallel batch calls (technique 1) by phase")
    out.append(_table([[p, RECORD.batch_calls[p], RECORD.batch_sets[p], f"{RECORD.batch_steps[p]:.3g}"]
                       for p in sorted(RECORD.batch_calls)], ["phase", "calls", "sets", "steps"]))
    return "\n".join(out)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="hybridsim-demo-profile", help="the demo's output folder")
    parser.add_argument("--json", dest="json_path", help="also write the raw records here")
    args = parser.parse_args()
    _install_numba_hooks()
    import hybridsim.app.cli  # noqa: F401  (what the console script imports before the demo runs)
    from hybridsim.app.demo import run_demo

    _install_phase_hooks()
    import_s, import_cpu_s = time.perf_counter() - STARTED, time.process_time() - STARTED_CPU
    RECORD.stack = []
    RECORD.stack.append("demo")
    started, started_cpu = time.perf_counter(), time.process_time()
    run_demo(out=args.out)
    RECORD.phase_s["demo"] += time.perf_counter() - started
    RECORD.phase_cpu_s["demo"] += time.process_time() - started_cpu
    RECORD.phase_calls["demo"] += 1
    total, total_cpu = time.perf_counter() - STARTED, time.process_time() - STARTED_CPU
    print("\n" + report(total, import_s, total_cpu, import_cpu_s), file=sys.stderr)
    if args.json_path:
        with open(args.json_path, "w", encoding="utf-8") as handle:
            json.dump({"total_s": total, "total_cpu_s": total_cpu, "import_s": import_s, "import_cpu_s": import_cpu_s,
                       "phases": dict(RECORD.phase_s), "phases_cpu": dict(RECORD.phase_cpu_s),
                       "compiles": RECORD.compiles, "numba_cache_dir": os.environ.get("NUMBA_CACHE_DIR")}, handle, indent=1)


if __name__ == "__main__":
    main()
