"""``python -m mechatron.cli``: the ``mechatron`` command (as the single-module cli.py allowed)."""

from mechatron.cli import app

if __name__ == "__main__":  # pragma: no cover
    app()
