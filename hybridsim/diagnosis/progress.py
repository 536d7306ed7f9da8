"""Progress lines of the diagnosis on stderr."""

from __future__ import annotations

import sys


def say(progress, text):
    """Print ``diagnose: text`` on stderr when ``progress``."""
    if progress:
        print(f"diagnose: {text}", file=sys.stderr, flush=True)
