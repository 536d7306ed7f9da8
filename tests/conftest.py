import importlib.util
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
os.environ.setdefault("MPLBACKEND", "Agg")
# The suite runs in one process per core (README: pytest -n auto). OpenBLAS would start a pool of a
# thread per core in each, and those pools spin on the cores the other processes need: measured on
# 2 cores, warm cache, 614 tests, 183.5 s with the pools against 121.7 s without (one process: 215
# and 205 s, 257 and 204 CPU s). Set here, before numpy's first import (pytest and its plugins do not
# import it), and inherited by the subprocesses the tests start.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

if importlib.util.find_spec("xdist") is not None:

    def pytest_xdist_make_scheduler(config, log):
        # A file's tests stay in one process, so a module-scoped fixture (a whole diagnosis) runs
        # once. Chosen here, not by `--dist loadfile` in pyproject's addopts: pytest-benchmark takes
        # any --dist for a parallel run and would refuse the README's --benchmark-only. xdist's
        # default for -n is "load" (so an explicit --dist load reads the same and is taken too);
        # another --dist the user gives is left to xdist (None).
        if config.getoption("dist") != "load":
            return None
        from xdist.scheduler import LoadFileScheduling

        return LoadFileScheduling(config, log)
