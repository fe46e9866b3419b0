"""``python -m leafusd.cli``: the ``leafusd`` command."""

from . import run

run()
