"""``mechatron explore``: an interactive Pareto explorer in the browser, live while a run goes.

>>> from mechatron.explore import create_app
>>> app = create_app(["runs/demo"])      # doctest: +SKIP
>>> app.run(port=8050)                   # doctest: +SKIP

Built on Dash (plotly), imported only when the app is asked for (``runs`` and ``cards`` need
neither). The numerical core never imports this package.
"""

__all__ = ["create_app", "serve"]


def __getattr__(name):
    if name in __all__:
        from mechatron.explore import app

        return getattr(app, name)
    raise AttributeError(f"module 'mechatron.explore' has no attribute {name!r}")
