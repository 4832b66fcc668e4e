"""``python -m mechatron.cli``: the same app as the ``mechatron`` command."""

from mechatron.cli import app

app()
