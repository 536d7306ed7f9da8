"""numba's on-disk cache shared by processes: each save of an entry made atomic by a file lock.

:func:`serialise_cache_saves` is called by the package before any kernel is
defined (``hybridsim/__init__.py``).
"""

import contextlib

from numba.core import caching

try:
    import fcntl
except ImportError:  # not POSIX: numba's saves as they are
    fcntl = None


@contextlib.contextmanager
def _index_locked(index_path):
    """An exclusive advisory lock on ``<index_path>.lock`` while the block runs (none without ``fcntl``)."""
    try:
        lock = open(f"{index_path}.lock", "a", encoding="ascii") if fcntl is not None else None
    except OSError:  # numba checked the folder is writable; if the lock file is refused, save as numba does
        lock = None
    if lock is None:
        yield
        return
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def serialise_cache_saves():
    """Make numba's save of a cache entry atomic across processes (a file lock per kernel's index).

    numba saves an entry by reading the kernel's index, taking the first free data-file number,
    and writing the index and the data file (each by a rename).  Two processes saving different
    signatures of one kernel at the same moment can both take the same number, and one index
    write then drops the other's entry (numba issue 10128 is this race in its ufunc caches).  A
    cold ``hybridsim demo`` compiles in two processes at once where a core is free
    (:mod:`hybridsim.app.warm`), and users run several processes on one cache, so each save
    holds a lock on a file beside the index.  Loads need none: every file is replaced by rename.
    """
    save = caching.IndexDataCacheFile.save
    if getattr(save, "serialised", False):
        return

    def locked_save(self, key, data):
        with _index_locked(self._index_path):
            return save(self, key, data)

    locked_save.serialised = True
    locked_save.unlocked = save
    caching.IndexDataCacheFile.save = locked_save

