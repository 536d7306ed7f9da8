"""numba's on-disk cache shared by processes: each save of an entry made atomic by a file lock.

:func:`serialise_cache_saves` is called by the package before any kernel is
defined (``hybridsim/__init__.py``).
"""

import contextlib
import time

from numba.core import caching

try:
    import fcntl
except ImportError:  # not POSIX: numba's saves as they are
    fcntl = None

#: How long a save waits for another process's save of the same kernel before it saves unlocked, s
#: (a save takes milliseconds; a process stopped while holding the lock must not stop every other).
LOCK_WAIT_S = 30.0
_POLL_S = 0.01


def locks_saves():
    """True if saves are serialised here (POSIX ``flock`` available and numba's save wrapped)."""
    return fcntl is not None and getattr(caching.IndexDataCacheFile.save, "serialised", False)


@contextlib.contextmanager
def _index_locked(index_path, *, wait_s=LOCK_WAIT_S):
    """An exclusive advisory lock on ``<index_path>.lock`` while the block runs, where one can be had.

    No lock (the block runs as numba would run it) without ``fcntl``, where the lock file cannot be
    opened (another user's, in a shared cache), where the file system refuses ``flock`` (some NFS
    and FUSE mounts), or after ``wait_s`` of waiting.
    """
    lock = None
    if fcntl is not None:
        try:
            lock = open(f"{index_path}.lock", "a", encoding="ascii")
        except OSError:
            lock = None
    if lock is None:
        yield
        return
    with lock:
        held = False
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
                held = True
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    break
                time.sleep(_POLL_S)
            except OSError:  # flock not supported here
                break
        try:
            yield
        finally:
            if held:
                fcntl.flock(lock, fcntl.LOCK_UN)


def serialise_cache_saves():
    """Make numba's save of a cache entry atomic across processes (a file lock per kernel's index).

    numba saves an entry by reading the kernel's index, taking the first free data-file number,
    and writing the index and the data file (each by a rename).  Two processes saving different
    signatures of one kernel at the same moment can both take the same number, and one index
    write then drops the other's entry.  A cold ``hybridsim demo`` compiles in two processes at
    once where a core is free (:mod:`hybridsim.app.warm`), and users run several processes on one
    cache, so each save holds a lock on a file beside the index (the lock files stay: deleting one
    that another process holds would end the exclusion).  A load takes no lock: it reads whole
    files, each replaced by rename; one that finds a new index entry before its data file is
    written finds no file and compiles instead.  numba's issue 10128 is a related race, between the
    two files of a ufunc's entry, for which its developers suggested a file lock.  Where numba's
    cache class does not have the parts wrapped here (another numba version), nothing is changed.
    """
    file_class = getattr(caching, "IndexDataCacheFile", None)
    save = getattr(file_class, "save", None)
    if save is None or getattr(save, "serialised", False):
        return

    def locked_save(self, key, data):
        index_path = getattr(self, "_index_path", None)
        if index_path is None:
            return save(self, key, data)
        with _index_locked(index_path):
            return save(self, key, data)

    locked_save.serialised = True
    locked_save.unlocked = save
    file_class.save = locked_save
