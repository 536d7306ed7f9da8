"""The numba decorators of the kernels: one set of options, and how each kind of helper is compiled.

``cache=True`` so compiled kernels survive the process; ``error_model="numpy"``
so float division never raises (kernels never raise: they return a status),
which also removes a zero test from every division in the step loops.
"""

from numba import njit

kernel = njit(cache=True, error_model="numpy")

#: For a kernel that Python threads call at once (technique 1's lock kernel, one call per
#: parameter set in a batch): the GIL is released for the whole call.
nogil_kernel = njit(cache=True, nogil=True, error_model="numpy")


def typed_kernel(signature):
    """:data:`kernel` compiled for ``signature`` only (at import, or loaded from the cache).

    For a kernel called from many others with integer settings: numba would otherwise compile
    one specialisation per mix of literal and run-time integers at its call sites.
    """
    return njit(signature, cache=True, error_model="numpy")


#: For the few per-step helpers where a call would cost the step loops time (the flow step's
#: solve, a slow state's or a fluid mass's step, a locked step with gas, recorded motion): inlined
#: at numba's IR level, so their callers see no call.  numba deep-copies and types the callee's IR
#: again at every call site and in each build of the loop, so everything else is a
#: :data:`called_kernel`.
inline_kernel = njit(cache=True, error_model="numpy", inline="always")

#: For helpers of the step loops and of technique 2 that are not :data:`inline_kernel`: compiled
#: once per signature and called; LLVM inlines the small ones into their callers when it links
#: them (numba links a callee's module in before the caller's last optimisation).  As IR-inlined
#: helpers these were half of the lock kernel's compilation (64-80 -> 30-50 CPU s for a first
#: ``simulate``), at equal speed per step (``benchmarks/kernel_ab.py``).  Without reference
#: counts, like the loops they serve: a helper allocates nothing, and one compiled first from
#: Python would otherwise carry counts into the loop that calls it later.
called_kernel = njit(cache=True, error_model="numpy", _nrt=False)


def typed_called_kernel(*argument_types):
    """:data:`called_kernel` compiled for these argument types only (at import, or from the cache).

    For a small helper that the loops call with constants at some sites (an event's mode,
    ``LOCKED``): numba would otherwise compile one specialisation per mix of literal and run-time
    arguments (four of ``log_event``), each a fixed ~0.2 CPU s of a cold start.
    """
    return njit(tuple(argument_types), cache=True, error_model="numpy", _nrt=False)

#: For a helper called at several sites of one kernel's inner step (technique 2's four RK4
#: stages): typed once, then inlined by LLVM at every site (numba's ``forceinline``, LLVM's
#: ``alwaysinline``), where an IR-inlined copy per site would be typed four times and a plain
#: call left the stage 1.3x slower.
llvm_inline_kernel = njit(cache=True, error_model="numpy", _nrt=False, forceinline=True)

#: For the step loops (technique 1's lock logic, the peers' integrator): compiled without numba's
#: reference counting.  numba counts a reference up and down (an atomic operation, through a call)
#: wherever an inlined helper binds an array argument to a name of its own, and its pruning pass
#: removes the pairs only on straight or simply branched paths: in the hooks' step loop six arrays
#: were counted up and down at every step of a fluid mass, and ``slots`` at every parallel force,
#: a third of that loop's time.  A step loop allocates nothing and keeps no array beyond its call
#: (its callers, counted as usual, own the arrays), so it needs no counts.  ``_nrt`` is numba's
#: own switch for this (its tests use it); ``tests/test_gas_column.py`` checks that it still acts.
loop_kernel = njit(cache=True, error_model="numpy", _nrt=False)
