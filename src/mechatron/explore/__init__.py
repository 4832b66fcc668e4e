"""``mechatron explore``: an interactive Pareto explorer in the browser, live while a run goes.

>>> from mechatron.explore import create_app
>>> app = create_app(["runs/demo"])      # doctest: +SKIP
>>> app.run(port=8050)                   # doctest: +SKIP

Built on Dash (plotly). The numerical core never imports this package.
"""

from mechatron.explore.app import create_app, serve

__all__ = ["create_app", "serve"]
