"""Progress of the diagnosis on stderr: its lines, or a bar's notes in a terminal.

``progress`` is false (silent), true (the ``diagnose: text`` lines), or a
:class:`hybridsim.progress.Progress` made by :func:`hybridsim.diagnosis.pipeline.diagnose`
(a bar counting the fits in a terminal, the same lines otherwise).
"""

from __future__ import annotations

import sys


def say(progress, text):
    """Report ``text``: ``diagnose: text`` on stderr, or the bar's note."""
    if hasattr(progress, "note"):
        progress.note(text)
    elif progress:
        print(f"diagnose: {text}", file=sys.stderr, flush=True)


def holdout_text(nrmse_holdout, gain=None):
    """``hold-out 0.1234`` (with `` (+5.0%)`` for a ``gain``) for a progress line; ``no hold-out`` for NaN (none held out)."""
    if nrmse_holdout != nrmse_holdout:
        return "no hold-out"
    return f"hold-out {nrmse_holdout:.4f}" + ("" if gain is None else f" ({gain:+.1%})")


def advance(progress, count=1):
    """Count ``count`` more steps of the diagnosis done (a bar moves; the lines do not change)."""
    if hasattr(progress, "update"):
        progress.update(count)
