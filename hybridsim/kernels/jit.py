"""The one numba decorator all kernels use.

``cache=True`` so compiled kernels survive the process; ``error_model="numpy"``
so float division never raises (kernels never raise: they return a status),
which also removes a zero test from every division in the step loops.
"""

from numba import njit

kernel = njit(cache=True, error_model="numpy")

#: For small helpers called in the step loops with array arguments: inlining at the
#: numba IR level lets the reference-count increments on those arrays be pruned.
inline_kernel = njit(cache=True, error_model="numpy", inline="always")
