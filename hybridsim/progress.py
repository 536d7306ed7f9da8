"""Progress of a long command on stderr: a bar in a terminal, plain lines in logs.

A shared leaf (it imports nothing of the package), so any layer above the
kernels may report through it:

>>> from hybridsim.progress import Progress
>>> with Progress(10, description="sweep", unit="sets", quiet=True) as progress:  # doctest: +SKIP
...     progress.update(5)          # prints "sweep: 5/10 sets"
...     progress.update(5)          # prints "sweep: 10/10 sets"

With a terminal on stderr and ``quiet`` false the same calls draw a tqdm bar,
which shows what is being done, the rate and an estimate of the time left.
Otherwise (stderr redirected to a file or a pipe, ``--quiet``, or tqdm not
installed) each update prints one plain line, as the commands always have, so
logs keep a readable record.  Commands whose plain record is a line per step
rather than a count (fit, diagnose, prove) pass ``count_lines=False`` and report
each step with :meth:`Progress.note`: the bar's postfix in a terminal, the
step's own line (``"diagnose: text"``) otherwise.  docs/design.md section 9.
"""

from __future__ import annotations

import sys


def is_terminal(stream):
    """True where ``stream`` is a terminal (progress drawn or rewritten in place), False for a file, a pipe or a closed stream."""
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty and isatty())
    except (OSError, ValueError):  # a closed or detached stream
        return False


class Progress:
    """Count work done out of a known total, and show it.

    Parameters
    ----------
    total : int
        Units of work in all (sets, recordings, candidates ...).
    description : str
        What is being done; the prefix of every line and the bar's label.
    unit : str, optional
        The unit's plural name, ``"items"`` by default.
    quiet : bool, optional
        No bar even in a terminal (``--quiet``); the plain lines still appear.
    stream : file, optional
        Where to report; ``sys.stderr`` by default.
    count_lines : bool, optional
        Without a bar, print a ``"description: done/total unit"`` line per update
        (default); false: updates print nothing, only :meth:`note` does.
    """

    def __init__(self, total, *, description, unit="items", quiet=False, stream=None, count_lines=True):
        self.total = int(total)
        self.description = description
        self.unit = unit
        self.done = 0
        self.count_lines = count_lines
        self.stream = sys.stderr if stream is None else stream
        self._bar = None
        if not quiet and is_terminal(self.stream):
            try:
                from tqdm import tqdm
            except ImportError:  # the plain lines are the fallback, never an error
                tqdm = None
            if tqdm is not None:
                self._bar = tqdm(total=self.total, desc=description, unit=f" {unit}", file=self.stream,
                                 dynamic_ncols=True, leave=True)
        self._uses_bar = self._bar is not None

    @property
    def shows_bar(self):
        """True when a tqdm bar is drawn (or was, once closed), False when plain lines are printed."""
        return self._uses_bar

    def update(self, count=1, *, status=None):
        """Record ``count`` more units done; ``status`` is a short note of what is going on."""
        self.done += int(count)
        if self._bar is not None:
            if status:
                self._bar.set_postfix_str(status, refresh=False)
            self._bar.update(int(count))
            return
        if not self.count_lines:
            return
        note = f" ({status})" if status else ""
        print(f"{self.description}: {self.done}/{self.total} {self.unit}{note}", file=self.stream, flush=True)

    def note(self, text):
        """What is being done now: the bar's postfix, or the line ``"description: text"`` without a bar."""
        if self._bar is not None:
            self._bar.set_postfix_str(text)
            return
        print(f"{self.description}: {text}", file=self.stream, flush=True)

    def write(self, text, *, file=None):
        """Print a result line on ``file`` (stdout by default) without breaking the bar."""
        file = sys.stdout if file is None else file
        if self._bar is not None:
            self._bar.write(text, file=file)
            return
        print(text, file=file, flush=True)

    def finish(self):
        """Count the rest as done (steps a search skipped), so the bar closes full."""
        if self.done < self.total:
            self.update(self.total - self.done)

    def close(self):
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()
        return False
