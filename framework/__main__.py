"""``python -m hearshape`` is the ``hearshape`` command."""

from hearshape.cli import run

run()
