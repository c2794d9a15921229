"""Every registered task by its class name, built-in and third-party alike (through the registry)::

    from hearshape.tasks import Match, Recover, SuperResolution

    result = SuperResolution()(model, "low.ply")

``dir(hearshape.tasks)`` lists them. The interface they share is :mod:`hearshape.task`.
"""

from __future__ import annotations


def __getattr__(name: str):
    from hearshape.errors import UnknownComponentError
    from hearshape.registry import default_registry

    if name == "__all__":  # ``from hearshape.tasks import *``: every registered task
        return default_registry().names("task")
    if name.startswith("__"):
        raise AttributeError(name)

    try:
        return default_registry().get("task", name)
    except UnknownComponentError as exc:
        raise AttributeError(str(exc)) from None


def __dir__() -> list[str]:
    from hearshape.registry import default_registry

    return default_registry().names("task")
