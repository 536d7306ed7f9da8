"""Exceptions that carry where bad input came from.

The command line maps :class:`InputError` to exit status 2 with its one-line
message and no traceback; anything else is an internal failure (exit 1).
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input: a config key, a recording cell, a command-line option.

    Parameters
    ----------
    message : str
        What is wrong, in plain words.
    file : str, optional
        The file the bad value came from.
    line, column : int or str, optional
        1-based line number and column (index or name) inside ``file``.
    key : str, optional
        Dotted config key or option name (``fluid.viscosity_Pa_s``, ``--dt``).
    """

    def __init__(self, message, *, file=None, line=None, column=None, key=None):
        self.file = None if file is None else str(file)
        self.line = line
        self.column = column
        self.key = key
        self.reason = message
        super().__init__(self._format())

    def _format(self):
        where = []
        if self.file is not None:
            where.append(self.file)
        if self.line is not None:
            where.append(f"line {self.line}")
        if self.column is not None:
            where.append(f"column {self.column}")
        if self.key is not None:
            where.append(f"key '{self.key}'")
        prefix = ", ".join(where)
        return f"{prefix}: {self.reason}" if prefix else self.reason


class NumericalError(RuntimeError):
    """A solver reported numerical trouble (chattering, instability, non-convergence).

    Attributes
    ----------
    status : int
        The kernel's status code (see :mod:`hybridsim.simulation.status`).
    time_s : float
        Simulation time at which the trouble was detected.
    """

    def __init__(self, message, *, status, time_s=float("nan")):
        self.status = status
        self.time_s = time_s
        super().__init__(message)
