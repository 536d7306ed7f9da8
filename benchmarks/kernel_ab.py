"""Technique 1 and 2 kernel time per step of several source trees, measured in ONE process.

On a shared machine separate processes see different load; here each tree is imported in turn
(its ``hybridsim`` modules then dropped from ``sys.modules``, its functions kept), and the runs
are interleaved call by call, the trees' order rotating every round.  The time is the calling
thread's CPU time (``time.thread_time``) around the kernel call inside ``simulate`` (the
``elapsed_s`` it reports), divided by the steps; the figure is the minimum over the rounds.
Ratios are against the first tree.  Pass the same tree twice to see the method's own spread.

    NUMBA_NUM_THREADS=1 python benchmarks/kernel_ab.py --rounds 100 /path/to/old /path/to/new

Each tree compiles its kernels once (or loads them from numba's cache).
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
import types

NAMES = ("seed", "seal_friction", "entrained_air", "thermal_drift", "field_lag", "fluid_inertia", "flow_yield_loss",
         "preyield_flow", "gas_spring", "field_viscosity", "yield_saturation", "inverse")


def load(tree):
    """(simulate, SineMotion, nominal_config, effects) of the package under ``tree``, its modules then dropped."""
    sys.path.insert(0, tree)
    try:
        import hybridsim.simulation.methods as methods

        if not methods.__file__.startswith(tree):
            raise SystemExit(f"{tree}: hybridsim was imported from {methods.__file__}")
        # the kernel's own time as CPU time of this thread (simulate reports perf_counter's)
        methods.time = types.SimpleNamespace(perf_counter=time.thread_time)
        from hybridsim import SineMotion, nominal_config, simulate
        from hybridsim import effects

        return simulate, SineMotion, nominal_config, effects
    finally:
        for name in [m for m in sys.modules if m == "hybridsim" or m.startswith("hybridsim.")]:
            del sys.modules[name]
        sys.path.remove(tree)


def runner(package, name):
    """One second at 2 Hz, 8 mm, 2 kV/mm, dt 1e-5: technique 1 with effect ``name`` (or none), or technique 2."""
    simulate, SineMotion, nominal_config, effects = package
    config, motion = nominal_config(), SineMotion(8e-3, 2.0)
    if name == "inverse":
        return lambda: simulate(config, motion, 2.0, duration_s=1.0, dt_s=1e-5, method="inverse")
    chosen = None if name == "seed" else {name: effects.get(name).generator}
    return lambda: simulate(config, motion, 2.0, duration_s=1.0, dt_s=1e-5, effects=chosen)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs="+", help="source trees (each holding a hybridsim/ folder)")
    parser.add_argument("--rounds", type=int, default=100)
    parser.add_argument("--names", default=",".join(NAMES), help="effects (seed: none; inverse: technique 2)")
    args = parser.parse_args()
    names = args.names.split(",")
    packages = [load(tree) for tree in args.trees]
    runs = {(i, name): runner(package, name) for i, package in enumerate(packages) for name in names}
    for run in runs.values():
        run()  # compile or load
    best = collections.defaultdict(lambda: float("inf"))
    order = list(range(len(packages)))
    for round_number in range(args.rounds):
        shift = round_number % len(order)
        for name in names:
            for i in order[shift:] + order[:shift]:
                result = runs[i, name]()
                best[i, name] = min(best[i, name], result.elapsed_s / result.steps * 1e9)
    print("ns per step (min over rounds); ratios against " + args.trees[0])
    for i, tree in enumerate(args.trees):
        print(f"  [{i}] {tree}")
    for name in names:
        figures = "  ".join(f"{best[i, name]:7.1f}" for i in order)
        ratios = "  ".join(f"{best[i, name] / best[0, name]:.3f}" for i in order[1:])
        print(f"{name:18s} {figures}   ratios {ratios}")


if __name__ == "__main__":
    main()
