"""``python -m hearshape`` is the ``hearshape`` command."""

from hearshape.console import run

run()
