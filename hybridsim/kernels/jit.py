"""The one numba decorator all kernels use.

``cache=True`` so compiled kernels survive the process; ``error_model="numpy"``
so float division never raises (kernels never raise: they return a status),
which also removes a zero test from every division in the step loops.
"""

from numba import njit

kernel = njit(cache=True, error_model="numpy")


def typed_kernel(signature):
    """:data:`kernel` compiled for ``signature`` only (at import, or loaded from the cache).

    For a kernel called from many others with integer settings: numba would otherwise compile
    one specialisation per mix of literal and run-time integers at its call sites.
    """
    return njit(signature, cache=True, error_model="numpy")


#: For small helpers called in the step loops with array arguments: inlining at the
#: numba IR level lets the reference-count increments on those arrays be pruned.  Only for
#: what runs every step: each inlined copy is compiled again inside its caller (numba
#: deep-copies the callee's IR per call site), so a rare path calls a plain :data:`kernel`.
inline_kernel = njit(cache=True, error_model="numpy", inline="always")
