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
