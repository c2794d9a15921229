"""Ctrl-C and SIGTERM held over stretches that must not be cut, then handled as they would have been.

trimesh catches ``BaseException`` around each of its optional imports (scipy, networkx, PIL, ...),
to raise it later if the feature is used: a Ctrl-C or a SIGTERM that arrives while trimesh imports
was caught there too, and the command ran to its end with exit 0. :func:`import_held` imports such a
library with both signals held.
"""

from __future__ import annotations

import contextlib
import importlib
import sys
from types import ModuleType

__all__ = ["held", "import_held"]


@contextlib.contextmanager
def held():
    """SIGINT and SIGTERM held for the block, then handled as they would have been (in the main
    thread; elsewhere the block runs as it is). Python's own handlers, not the thread's signal mask:
    a signal the main thread blocks still reaches its handler through any other thread (BLAS's)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    before = {sig: signal.signal(sig, lambda signum, frame: pending.append(signum)) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in before.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)  # None: a handler set outside Python
        if pending:
            handler = before[pending[0]]
            if callable(handler):
                handler(pending[0], None)  # Ctrl-C's KeyboardInterrupt, the command's SIGTERM
            elif handler == signal.SIG_DFL:
                signal.raise_signal(pending[0])  # its default action, now


def import_held(name: str) -> ModuleType:
    """``import name`` with SIGINT and SIGTERM held while it runs (once: later calls find it imported)."""
    module = sys.modules.get(name)
    if module is not None:
        return module
    with held():
        return importlib.import_module(name)
