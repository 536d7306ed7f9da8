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
    """Our own numerical failure (chattering, instability, non-convergence, a non-finite result).

    Never the user's fault: the command line reports it with exit status 1.

    Parameters
    ----------
    message : str
        What failed, in plain words.
    status : int, optional
        The kernel's status code (see :mod:`hybridsim.simulation.status`); None
        when the failure was found outside a kernel.
    time_s : float, optional
        Simulation time at which the trouble was detected, s.
    recording : str, optional
        Name of the recording being simulated or fitted, where there is one.
    step : str, optional
        The step of the computation (``"refit of channel_skew"``, say).
    """

    def __init__(self, message, *, status=None, time_s=float("nan"), recording=None, step=None):
        self.status = status
        self.time_s = time_s
        self.recording = recording
        self.step = step
        self.reason = message
        where = ", ".join(part for part in (f"recording {recording}" if recording else None,
                                            f"step: {step}" if step else None) if part)
        super().__init__(f"{message} ({where})" if where else message)
