"""The console script: ``hearshape`` on the command line.

It imports the command (numpy, jsonargparse and the rest) inside its own ``try``, so that Ctrl-C
during those first imports ends as it does later: one line and exit 130, not a traceback.
"""

from __future__ import annotations

import sys

__all__ = ["run"]

INTERRUPTED = 130  # what a shell reports for a command stopped by SIGINT


def run() -> None:
    """Run ``hearshape`` with ``sys.argv``; exit with its code."""
    try:
        from hearshape.cli import run as command
    except KeyboardInterrupt:
        print("hearshape: interrupted", file=sys.stderr)
        sys.exit(INTERRUPTED)
    command()
