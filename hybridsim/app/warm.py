"""A head start for a first run on an empty numba cache: a second process compiles half of it.

On an empty cache, two thirds of a first ``hybridsim demo`` is numba compiling
kernel after kernel on one core (numba compiles under one lock per process).
Most of it is the lock kernel, whose step loop is compiled twice: the hooks'
specialisation and the seed model's (:func:`hybridsim.kernels.lock.run_lock_logic`
calls one or the other).  Where a second core is free, :func:`start` runs a
child process (the same interpreter and package) that compiles the loop's seed
specialisation into the same on-disk cache, through
:func:`hybridsim.kernels.lock.run_seed_loop` (the same argument types as
:func:`~hybridsim.kernels.lock.run_lock_logic`, so the same cache entry), and
prints ``seed`` when it is saved.

The demo meanwhile compiles the hooks' specialisation (through
:func:`hybridsim.kernels.lock.run_hooked_loop`) and then technique 2
(:meth:`HeadStart.compile_the_other_half`), and waits, at most :data:`WAIT_S`,
for the child's ``seed``.  Its first technique-1 run then finds both halves in
numba's cache.  The two halves take about as long (both processes compile the
helpers they share), so technique 2 on the demo's side is the child's margin:
without it the demo would reach the seed half a second before the child had
saved it, and compile it again.  If the child is late or fails, the demo
compiles what is missing itself: the same machine code either way, only the
time differs.  numba's cache saves are serialised across processes
(:func:`hybridsim.kernel_cache.serialise_cache_saves`).

The gate (:func:`decision`): numba's JIT on, the lock kernel not in the cache,
and at least :data:`FREE_CORES_NEEDED` of a core idle beside the one the demo
uses, read from ``/proc/stat`` over :data:`SAMPLE_S` (without a free core the
child would only halve the demo's).  ``HYBRIDSIM_WARM=0`` never starts it,
``HYBRIDSIM_WARM=1`` starts it whatever the load (the cache and the JIT still
decide).
"""

from __future__ import annotations

import os
import select
import subprocess
import sys
import time
from dataclasses import dataclass, field

#: Idle share of a core needed beside the demo's own before the child is started.
FREE_CORES_NEEDED = 0.7
#: How long the idle CPU time is sampled, s.
SAMPLE_S = 0.2
#: How long the demo waits for the child's seed half once its own half is compiled, s (the
#: seed half alone takes ~11 CPU s: a child later than this is left, and the demo compiles it).
WAIT_S = 8.0
#: How long :meth:`HeadStart.finish` waits for the child before it stops it, s.
FINISH_WAIT_S = 10.0
#: The child's program: compile the targets, printing each stage's name, then exit.
CHILD_CODE = "from hybridsim.app.warm import compile_targets; compile_targets()"
#: The child's stages, in its order.
STAGES = ("seed",)


def _seed_job(duration_s=1e-3):
    """A short technique-1 job at the seed conditions (what the demo runs first)."""
    from hybridsim.model.config import nominal_config
    from hybridsim.model.inputs import FieldSchedule, SineMotion
    from hybridsim.simulation import methods

    return methods.prepare(nominal_config(), SineMotion(8e-3, 2.0), FieldSchedule.constant(2.0), method="lock",
                           duration_s=duration_s, dt_s=1e-5)


def _run_half(kernel):
    """Run one of the loop's trampolines on the seed job (compiling or loading it); return its status."""
    from hybridsim.simulation import methods

    run, _ = methods._lock_run(_seed_job(), max_switches_per_step=8, locate_events=True, slots=None, kernel=kernel)
    return run[0]


def _compile_technique_2():
    """Run technique 2 for a millisecond at the seed conditions (compiling or loading its kernel)."""
    from hybridsim.model.config import nominal_config
    from hybridsim.model.inputs import FieldSchedule, SineMotion
    from hybridsim.simulation.methods import simulate

    simulate(nominal_config(), SineMotion(8e-3, 2.0), FieldSchedule.constant(2.0), method="inverse",
             duration_s=1e-3, dt_s=1e-5)


def compile_targets(*, stream=None):
    """The child's work: the loop's seed half; the stage's name on ``stream`` (default stdout) when saved."""
    from hybridsim.kernels.lock import run_seed_loop

    stream = sys.stdout if stream is None else stream
    _run_half(run_seed_loop)
    print(STAGES[0], file=stream, flush=True)


@dataclass
class HeadStart:
    """A started child process, why it was started, and the stages it has reported."""

    process: subprocess.Popen
    reason: str
    done: list = field(default_factory=list)

    def wait_for(self, stage, *, timeout_s):
        """Read the child's stages until ``stage`` is among them; True if it is within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        pipe = self.process.stdout
        try:
            while stage not in self.done:
                remaining = deadline - time.monotonic()
                if pipe is None or remaining <= 0.0 or not select.select([pipe], [], [], remaining)[0]:
                    return False
                line = pipe.readline()
                if not line:  # the child has ended
                    return stage in self.done
                self.done.append(line.decode("ascii", "replace").strip())
        except (OSError, ValueError):
            return False
        return True

    def compile_the_other_half(self, *, wait_s=WAIT_S):
        """Compile the loop's hooks' half and technique 2 here, then wait up to ``wait_s`` for the child's seed half.

        Returns True if the child's seed half was saved in time.  Never raises:
        a failure leaves the first technique-1 run to compile what is missing.
        """
        from hybridsim.kernels.lock import run_hooked_loop

        try:
            _run_half(run_hooked_loop)
            _compile_technique_2()
        except Exception:  # noqa: BLE001 -- a speed-up only
            return False
        return self.wait_for(STAGES[0], timeout_s=wait_s)

    def finish(self, *, wait_s=FINISH_WAIT_S):
        """Wait up to ``wait_s`` for the child, stop it if it is still running; return its exit status.

        A child stopped here was compiling something the run no longer needs;
        numba writes each cache file under a temporary name and renames it, so
        it leaves no half-written entry.
        """
        try:
            return self.process.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()
        finally:
            if self.process.stdout is not None:
                self.process.stdout.close()


def lock_kernel_cached():
    """True if numba's cache holds the lock kernel, False if not, None if it cannot tell (no JIT, no cache)."""
    from hybridsim.kernels.lock import run_lock_logic

    cache_file = getattr(getattr(run_lock_logic, "_cache", None), "_cache_file", None)
    index_path = getattr(cache_file, "_index_path", None)
    if index_path is None:
        return None
    return os.path.exists(index_path)


def _cpu_times():
    """(idle, total) jiffies over all cores, from the first line of ``/proc/stat``."""
    with open("/proc/stat", encoding="ascii") as stat:
        values = [int(value) for value in stat.readline().split()[1:]]
    # user nice system idle iowait irq softirq steal: guest time is already inside user and nice
    return values[3] + values[4], sum(values[:8])


def idle_cores(*, sample_s=SAMPLE_S):
    """Cores idle over ``sample_s`` (this process sleeps meanwhile), or None where ``/proc/stat`` is not read."""
    try:
        idle_before, total_before = _cpu_times()
        time.sleep(sample_s)
        idle_after, total_after = _cpu_times()
    except (OSError, ValueError, IndexError):
        return None
    if total_after <= total_before:
        return None
    return os.cpu_count() * (idle_after - idle_before) / (total_after - total_before)


_READ = object()


def decision(*, environ=None, cached=_READ, idle=_READ):
    """(start the child?, why), from the environment, the cache and the idle cores.

    ``cached`` and ``idle`` are read (:func:`lock_kernel_cached`,
    :func:`idle_cores`) where not given; None stands for "not known".
    """
    environ = os.environ if environ is None else environ
    wish = environ.get("HYBRIDSIM_WARM", "")
    if wish == "0":
        return False, "HYBRIDSIM_WARM=0"
    if environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        return False, "numba's JIT is off"
    cached = lock_kernel_cached() if cached is _READ else cached
    if cached is None:
        return False, "no numba cache"
    if cached:
        return False, "the lock kernel is cached"
    if wish == "1":
        return True, "HYBRIDSIM_WARM=1"
    idle = idle_cores() if idle is _READ else idle
    if idle is None:
        return False, "the idle cores are not known"
    if idle - 1.0 < FREE_CORES_NEEDED:
        return False, f"{idle:.2f} cores idle: none to spare beside the run's own"
    return True, f"{idle:.2f} cores idle"


def start(*, environ=None, command=None):
    """Start the child if :func:`decision` says so; return its :class:`HeadStart`, or None.

    Never raises: a head start that cannot start leaves the run as it was.
    ``command`` replaces the child's program (tests).
    """
    try:
        go, reason = decision(environ=environ)
        if not go:
            return None
        argv = command if command is not None else [sys.executable, "-c", CHILD_CODE]
        # unbuffered: a stage line read must not leave the next one in a buffer that select cannot see
        process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                   bufsize=0, env=None if environ is None else dict(environ))
        return HeadStart(process, reason)
    except Exception:  # noqa: BLE001 -- a speed-up only: any failure leaves the run to compile alone
        return None
