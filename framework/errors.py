"""The one small error hierarchy of hearshape.

Every error a user can cause derives from :class:`HearshapeError`, so the CLI can answer any of them
with one clear line and exit code 2, and Python callers can catch them all at once. Messages say what
was expected and what came.
"""

from __future__ import annotations


class HearshapeError(Exception):
    """Base class of every error that bad input, options or configuration can cause."""


class InvalidShapeError(HearshapeError, ValueError):
    """A mesh, point cloud or contour that a computation cannot accept as it is."""


class ShapeIOError(HearshapeError, OSError):
    """A file that is missing, empty, unreadable or of a format hearshape does not read."""


class InvalidOptionError(HearshapeError, ValueError):
    """An option value outside what a component or function accepts."""


class UnknownComponentError(HearshapeError, KeyError):
    """A (kind, name) pair that no registered plugin provides."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class DuplicateComponentError(HearshapeError):
    """Two plugins register components of the same kind under the same name."""


class SpectrumError(HearshapeError, ArithmeticError):
    """The eigenvalue problem cannot give what was asked (too many eigenvalues, disconnected operator)."""


def is_ours(cls: type) -> bool:
    """Whether a class is hearshape's own (its bugs are ours, and keep their traceback) or a plugin's."""
    return cls.__module__ == "hearshape" or cls.__module__.startswith("hearshape.")


def plugin_call(cls: type, method: str, call, returns: type, expected: str):
    """``call()``, a plugin's ``cls.method``, with what it gets wrong in one line that names the class
    and its module: its own exception (chained, for its traceback in Python; hearshape's own classes
    keep theirs as they are), or a value that is not a ``returns`` (``expected`` says what it should be)."""
    who = f"{cls.__name__} ({cls.__module__})"
    try:
        out = call()
    except HearshapeError:
        raise
    except Exception as exc:
        if is_ours(cls):
            raise
        raise HearshapeError(f"{who} raised {type(exc).__name__} in {method}: {exc}") from exc
    if not isinstance(out, returns):
        raise HearshapeError(f"{who}: {method} should return {expected}, got {'None (no return?)' if out is None else 'a ' + type(out).__name__}")
    return out
