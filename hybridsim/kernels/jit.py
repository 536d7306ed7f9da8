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

#: For the step loops (technique 1's lock logic, the peers' integrator): compiled without numba's
#: reference counting.  numba counts a reference up and down (an atomic operation, through a call)
#: wherever an inlined helper binds an array argument to a name of its own, and its pruning pass
#: removes the pairs only on straight or simply branched paths: in the hooks' step loop six arrays
#: were counted up and down at every step of a fluid mass, and ``slots`` at every parallel force,
#: a third of that loop's time.  A step loop allocates nothing and keeps no array beyond its call
#: (its callers, counted as usual, own the arrays), so it needs no counts.  ``_nrt`` is numba's
#: own switch for this (its tests use it); ``tests/test_gas_column.py`` checks that it still acts.
loop_kernel = njit(cache=True, error_model="numpy", _nrt=False)
