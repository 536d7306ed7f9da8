"""A head start for a first run on an empty numba cache: a second process compiles the hooks' loop.

On an empty cache, most of a first ``hybridsim demo`` is numba compiling
kernel after kernel on one core (numba compiles under one lock per process).
The largest is the lock kernel's step loop, built twice: the hooks' loop and
the seed model's (:func:`hybridsim.kernels.lock.needs_hooks` says which a run
needs, and the Python layer calls only that one).  The seed model's loop is
built without the hooks' code, so it compiles in well under half the time of
the hooks' loop, and the demo needs the hooks' loop only from its recording
set on.  Where a second core is free, :func:`start` runs a child process (the
same interpreter and package) that compiles the hooks' loop into the same
on-disk cache (:func:`hybridsim.simulation.methods.compile_lock_half`: the
half is a kernel of its own, :func:`~hybridsim.kernels.lock.run_hooked_loop`),
and writes ``hooks`` on a pipe of its own when it is saved.

The demo meanwhile compiles and runs what comes first: the seed model's loop,
technique 2, the reference, both cases.  Before its first run with an effect
on it waits (:meth:`HeadStart.wait_for_hooks`, at most :data:`WAIT_S`) for the
child's ``hooks``, and then finds the hooks' loop in numba's cache.  If the
child is late or fails, the demo compiles what is missing itself: the same
machine code either way, only the time differs.  numba's cache saves are
serialised across processes (:func:`hybridsim.kernel_cache.serialise_cache_saves`).

The gate (:func:`decision`): numba's JIT on, the hooks' loop not in the cache,
the cache saves locked, two CPUs this process may use, and at least
:data:`FREE_CORES_NEEDED` of a core idle beside the one the demo uses, read
from ``/proc/stat`` over :data:`SAMPLE_S` (without a free core the child would
only halve the demo's).  ``HYBRIDSIM_WARM=0`` never starts it,
``HYBRIDSIM_WARM=1`` starts it whatever the load (the cache and the JIT still
decide).
"""

from __future__ import annotations

import os
import select
import subprocess
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass

#: Idle share of a core needed beside the demo's own before the child is started.
FREE_CORES_NEEDED = 0.7
#: How long the idle CPU time is sampled, s.
SAMPLE_S = 0.2
#: How long the demo waits for the child's hooks' loop before its first run with an effect, s.  The
#: child needs about 30 CPU s for it and the demo about 25 s to get there, so the wait is a few
#: seconds where the child has its core; a child later than this (its core taken since it started)
#: is stopped, and the demo compiles the loop itself.
WAIT_S = 60.0
#: How long :meth:`HeadStart.finish` waits for the child before it stops it, s.
FINISH_WAIT_S = 10.0
#: What the child writes on its pipe once the hooks' loop is in the cache.
STAGE = b"hooks\n"
#: The child's program; its argument is the file descriptor of the pipe to write :data:`STAGE` on.
CHILD_CODE = "import sys; from hybridsim.app.warm import compile_targets; compile_targets(int(sys.argv[1]))"


def _seed_conditions():
    """(config, motion, field) of the demo's first run: 8 mm, 2 Hz, 2 kV/mm on the nominal rig."""
    from hybridsim.model.config import nominal_config
    from hybridsim.model.inputs import FieldSchedule, SineMotion

    return nominal_config(), SineMotion(8e-3, 2.0), FieldSchedule.constant(2.0)


def compile_half(half):
    """Compile (or load) one half of the lock kernel's step loop at the seed conditions; return its status."""
    from hybridsim.simulation.methods import compile_lock_half

    return compile_lock_half(*_seed_conditions(), half=half)


def compile_targets(stage_fd):
    """The child's work: the hooks' loop, then :data:`STAGE` on the file descriptor ``stage_fd``."""
    compile_half("hooks")
    os.write(stage_fd, STAGE)
    os.close(stage_fd)


@dataclass
class HeadStart:
    """A started child process, the read end of its stage pipe, and why it was started."""

    process: subprocess.Popen
    stage_fd: int
    reason: str
    seen: bytes = b""
    #: told in one line when a wait for the child begins (:func:`start`'s ``report``), or None
    report: object = None

    def wait_for_stage(self, *, timeout_s):
        """True if the child reports :data:`STAGE` within ``timeout_s`` (False at once if it ends without)."""
        deadline = time.monotonic() + timeout_s
        try:
            while STAGE not in self.seen:
                # at least one look, even at a timeout of 0 (what is already on the pipe counts)
                remaining = max(0.0, deadline - time.monotonic())
                if not select.select([self.stage_fd], [], [], remaining)[0]:
                    return False
                chunk = os.read(self.stage_fd, 64)
                if not chunk:  # the child has ended (or closed its end)
                    return False
                self.seen += chunk
        except (OSError, ValueError):
            return False
        return True

    def wait_for_hooks(self, *, wait_s=WAIT_S):
        """Wait up to ``wait_s`` for the child's hooks' loop; True if it was saved in time.

        If not, the child is stopped (the next run with an effect compiles the
        loop itself).  Never raises; a second call answers at once.
        """
        if STAGE in self.seen:
            return True
        if self.stage_fd < 0:
            return False
        if self.wait_for_stage(timeout_s=0.0):
            return True
        if self.report is not None:
            self.report(f"waiting for the second process's hooks' loop (at most {wait_s:.0f} s)")
        if self.wait_for_stage(timeout_s=wait_s):
            return True
        self.stop()
        return False

    def stop(self):
        """Stop the child now (if it still runs) and reap it; return its exit status."""
        return self.finish(wait_s=0.0)

    def finish(self, *, wait_s=FINISH_WAIT_S):
        """Wait up to ``wait_s`` for the child, stop it if it still runs; return its exit status.

        A child stopped here was compiling something the run no longer needs;
        numba writes each cache file under a temporary name and renames it, so
        it leaves no half-written entry.
        """
        try:
            return self.process.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()
        except BaseException:  # an interrupt while waiting: never leave it running, and pass it on
            self.process.kill()
            self.process.wait()
            raise
        finally:
            if self.stage_fd >= 0:  # closed once only: a second close could hit a descriptor reused since
                try:
                    os.close(self.stage_fd)
                except OSError:
                    pass
                self.stage_fd = -1


def hooks_loop_cached():
    """True if numba's cache holds the hooks' loop, False if not, None if it cannot tell (no JIT, no cache)."""
    from hybridsim.kernels.lock import run_hooked_loop

    cache_file = getattr(getattr(run_hooked_loop, "_cache", None), "_cache_file", None)
    index_path = getattr(cache_file, "_index_path", None)
    if index_path is None:
        return None
    return os.path.exists(index_path)


def usable_cpus():
    """CPUs this process may run on: its affinity, capped by a cgroup v2 quota where one is set."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    try:
        with open("/sys/fs/cgroup/cpu.max", encoding="ascii") as limit:
            quota, period = limit.read().split()[:2]
        if quota != "max":
            cpus = min(cpus, max(1, int(float(quota) / float(period))))
    except (OSError, ValueError):
        pass
    return cpus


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


def decision(*, environ=None, cached=_READ, idle=_READ, cpus=_READ, locked=_READ):
    """(start the child?, why), from the environment, the cache, the CPUs and the idle cores.

    ``cached``, ``idle``, ``cpus`` and ``locked`` are read (:func:`hooks_loop_cached`,
    :func:`idle_cores`, :func:`usable_cpus`,
    :func:`hybridsim.kernel_cache.locks_saves`) where not given; None stands for
    "not known".
    """
    from hybridsim.kernel_cache import locks_saves

    environ = os.environ if environ is None else environ
    wish = environ.get("HYBRIDSIM_WARM", "")
    if wish == "0":
        return False, "HYBRIDSIM_WARM=0"
    if environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        return False, "numba's JIT is off"
    if getattr(sys, "frozen", False):
        return False, "a frozen build"
    locked = locks_saves() if locked is _READ else locked
    if not locked:
        return False, "numba's cache saves are not locked here"
    cached = hooks_loop_cached() if cached is _READ else cached
    if cached is None:
        return False, "no numba cache"
    if cached:
        return False, "the hooks' loop is cached"
    cpus = usable_cpus() if cpus is _READ else cpus
    if cpus < 2:
        return False, f"{cpus} CPU usable"
    if wish == "1":
        return True, "HYBRIDSIM_WARM=1"
    idle = idle_cores() if idle is _READ else idle
    if idle is None:
        return False, "the idle cores are not known"
    if idle - 1.0 < FREE_CORES_NEEDED:
        return False, f"{idle:.2f} cores idle: none to spare beside the run's own"
    return True, f"{idle:.2f} cores idle"


def child_argv(stage_fd):
    """The child's command line: this interpreter, isolated from the working folder (``-P``)."""
    return [sys.executable, "-P", "-c", CHILD_CODE, str(stage_fd)]


def start(*, environ=None, command=None, report=None):
    """Start the child if :func:`decision` says so; return its :class:`HeadStart`, or None.

    Raises nothing of its own: a head start that cannot start leaves the run
    as it was (an interrupt is passed on, the child killed).  ``command(stage_fd)`` replaces :func:`child_argv` (tests).  ``report(line)``,
    if given, is told in one line why a first run on an empty cache takes
    long, with the child or without it (nothing where the cache is filled).
    """
    read_fd = write_fd = process = None
    try:
        go, reason = decision(environ=environ)
        if report is not None and (go or hooks_loop_cached() is False):
            how = "; a second process takes the hooks' loop meanwhile" if go else ", on one core"
            report(f"numba compiles the kernels on this first run{how} ({reason})")
        if not go:
            return None
        read_fd, write_fd = os.pipe()
        argv = (child_argv if command is None else command)(write_fd)
        # the child's stdout and stderr go nowhere: numba's debug output there must never fill a pipe
        # that nobody reads while the child holds a cache lock
        process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                   pass_fds=(write_fd,), env=None if environ is None else dict(environ))
        os.close(write_fd)
        write_fd = None
        return HeadStart(process, read_fd, reason, report=report)
    except BaseException as error:  # a speed-up only: any failure leaves the run to compile alone
        if process is not None:  # started, then interrupted: never leave it running
            process.kill()
            process.wait()
        for fd in (read_fd, write_fd):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        if not isinstance(error, Exception):
            raise
        return None


@contextmanager
def head_start(*, environ=None, report=None):
    """:func:`start` (``report`` as there) for a ``with`` block: the :class:`HeadStart` (or None), finished at its end.

    An exception in the block stops the child at once; otherwise the block's
    end waits for it (at most :data:`FINISH_WAIT_S`).  A command that runs
    the seed model first (the demo, a diagnosis's calibration) gains whatever
    the child has saved by the time it needs the hooks' loop, waiting or not.
    """
    started = start(environ=environ, report=report)
    try:
        yield started
    except BaseException:
        if started is not None:
            started.stop()
        raise
    if started is not None:
        started.finish()

