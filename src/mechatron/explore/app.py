"""The explorer's Dash app: fronts, histories, design cards, exports (``mechatron explore``).

Every script and style sheet is served by the installed packages (``serve_locally``; no
CDN, no assets folder). Requests name only run and front-member indices; the only files
served are :data:`~mechatron.explore.runs.SERVED_FILES` of the run directories given, and
the only problems built are those the runs recorded (the registry or pymoo's test problems).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import threading
from pathlib import Path

import numpy as np
from dash import ALL, MATCH, Dash, Input, Output, State, ctx, dcc, html, no_update
from flask import abort, send_file

from mechatron.experiments.runner import run_design
from mechatron.explore import figures
from mechatron.explore.cards import design_card, robustness, warm_up
from mechatron.explore.runs import SERVED_FILES, RunView, mcdm_picks, parse_weights
from mechatron.io import validate_design

REFRESH_MS = 2000
MAX_CARDS = 3
_STYLE_ROW = {"display": "flex", "gap": "12px", "flexWrap": "wrap", "alignItems": "flex-start"}
_CELL = {"padding": "2px 8px", "borderBottom": "1px solid #ddd", "fontSize": "12px", "textAlign": "left"}


def _fmt(value) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    return str(value)


def _table(columns, rows, **kwargs) -> html.Table:
    return html.Table([html.Thead(html.Tr([html.Th(c, style=_CELL) for c in columns])),
                       html.Tbody([html.Tr([html.Td(_fmt(v), style=_CELL) for v in row]) for row in rows])],
                      style={"borderCollapse": "collapse", "marginBottom": "6px"}, **kwargs)


class Explorer:
    """State of one explorer: the runs, the cards opened, their cache."""

    def __init__(self, run_dirs):
        self.runs = [RunView(p, label=self._label(p, run_dirs)) for p in run_dirs]
        self.cards: dict[int, dict] = {}
        self._picks: dict = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    @staticmethod
    def _label(path, all_paths) -> str:
        path = Path(path)
        names = [Path(p).name for p in all_paths]
        return path.name if names.count(path.name) == 1 else f"{path.parent.name}/{path.name}"

    def objective_names(self) -> list[str]:
        names: list[str] = []
        for run in self.runs:
            names += [n for n in run.objective_names if n not in names]
        return names

    def refresh(self) -> bool:
        return any([run.refresh() for run in self.runs])

    def front(self, xname, yname, logs, weights, filters: dict) -> tuple[dict, str]:
        """The front figure and a message (bad pseudo-weights), picks cached per run state."""
        message, picks = "", {}
        key_filters = tuple(sorted((n, lo, hi) for n, (lo, hi) in filters.items()))
        for r, run in enumerate(self.runs):
            if not len(run.F):
                continue
            try:
                w = parse_weights(weights, run.F.shape[1])
            except ValueError as error:
                message, w = str(error), None
            key = (r, run.version, key_filters, None if w is None else tuple(w))
            if key not in self._picks:
                keep = np.flatnonzero(figures.visible(run.F, run.objective_names, filters))
                self._picks[key] = {label: [int(keep[m]) for m in members]
                                    for label, members in mcdm_picks(run.F[keep], w).items()}
                if len(self._picks) > 256:
                    self._picks.pop(next(iter(self._picks)))
            picks[r] = self._picks[key]
        logs = logs or []
        return figures.front_figure(self.runs, xname, yname, "x" in logs, "y" in logs, filters, picks), message

    def open_card(self, r: int, k: int, clicked=None) -> int:
        """A card for member ``k`` of run ``r``'s front (simulated now); returns its id.

        ``clicked``: the objectives the page showed for the point; a live front may have been
        re-read since, so the member is looked up by them (IndexError if it has left the front)."""
        run = self.runs[r]
        if clicked is not None:
            clicked = np.asarray(clicked, dtype=float)
            if not (0 <= k < len(run.F) and np.array_equal(run.F[k], clicked)):
                same = np.flatnonzero(np.all(run.F == clicked, axis=1)) if run.F.shape[1:] == clicked.shape else []
                if not len(same):
                    raise IndexError("that design has left the front since the page was drawn (a live run); "
                                     "click a point of the redrawn front")
                k = int(same[0])
        x, F, row = run.design(k)
        card = {"run": r, "k": k, "row": row, "source": run.source, "x": x, "F": F, "error": ""}
        try:
            card.update(design_card(run.problem(), x, F))
        except Exception as error:  # a card that cannot be built says why, the page goes on
            card.update(objectives=[(n, float(f), None) for n, f in zip(run.objective_names, F)], summary=None,
                        views=[], note="", error=f"cannot simulate this design: {type(error).__name__}: {error}")
        with self._lock:
            cid = next(self._ids)
            self.cards[cid] = card
        return cid

    def card_layout(self, cid: int) -> html.Div:
        """Card ``cid`` drawn (built once, again after its robustness check)."""
        card = self.cards[cid]
        if "layout" not in card:
            card["layout"] = _card_layout(self, cid)
        return card["layout"]

    def design_file(self, cid: int) -> tuple[str, str]:
        """(file name, JSON text) of card ``cid``'s design, as ``mechatron evaluate --design`` reads it."""
        card = self.cards[cid]
        run = self.runs[card["run"]]
        objectives = ", ".join(f"{n} = {f!r}" for n, f in zip(run.objective_names, card["F"].tolist()))
        note = f"member {card['k']} (row {card['row']}) of {run.path} from {card['source']} ({objectives})"
        options = {k: v for k, v in run.info["config"].get("problem_options", {}).items() if k != "variant"}
        if options:
            note += f"; the run's problem options {json.dumps(options)} are not part of a design file"
        design = validate_design(run_design(run.info, card["x"], note), "design")
        return f"{run.label}-member{card['k']}.json", json.dumps(design, indent=2) + "\n"


# -- layout pieces ---------------------------------------------------------------------------
def _run_status(explorer: Explorer) -> list:
    items = []
    for r, run in enumerate(explorer.runs):
        parts = [html.Span("●", style={"color": figures.colour(r), "fontSize": "18px", "marginRight": "6px"}),
                 html.B(run.label), f" · {run.status}"]
        if run.info is not None:
            c = run.info["config"]
            parts.append(f" · {c.get('algorithm')} on {c.get('problem')} · {len(run.F)} designs"
                         + (f" from {run.source}" if run.source else ""))
            parts += [html.A(name, href=f"/files/{r}/{name}", style={"marginLeft": "8px"})
                      for name in ("pareto.csv", "history.csv", "run.json") if (run.path / name).exists()]
        if run.message:
            parts.append(html.Div(run.message, className="run-message", style={"color": "#b00", "marginLeft": "24px"}))
        items.append(html.Div(parts, className="run-status", style={"marginBottom": "4px"}))
    return items


def _filters(explorer: Explorer) -> list:
    out = []
    for name in explorer.objective_names():
        out.append(html.Div([
            html.Span(f"{name} ", style={"fontSize": "13px"}),
            dcc.Input(id={"type": "fmin", "name": name}, type="number", placeholder="min", debounce=True,
                      style={"width": "90px"}),
            dcc.Input(id={"type": "fmax", "name": name}, type="number", placeholder="max", debounce=True,
                      style={"width": "90px"})]))
    return out


def _card_layout(explorer: Explorer, cid: int) -> html.Div:
    card = explorer.cards[cid]
    run = explorer.runs[card["run"]]
    title = f"{run.label} · member {card['k']} (row {card['row']} of {card['source']})"
    objective_rows = [[n, rec, sim] for n, rec, sim in card["objectives"]]
    body = [html.Div([html.B(title), html.Button("✕", id={"type": "close", "card": cid}, title="close the card",
                                                   style={"float": "right"})]),
            _table(["objective", "recorded", "simulated now"], objective_rows, className="card-objectives")]
    summary = card["summary"]
    if summary is not None:
        status = summary["status"] + (f" ({summary['failure']})" if summary["failure"] else "")
        body.append(_table(["status", "violations", "peak |u| (N m)", "limit (N m)"],
                           [[status, summary["violation_count"], ", ".join(_fmt(v) for v in summary["max_abs_torque"]),
                             ", ".join(_fmt(v) for v in summary["torque_limit"])]], className="card-status"))
    if card["error"]:
        body.append(html.Div(card["error"], className="card-error", style={"color": "#b00"}))
    if card["note"]:
        body.append(html.Div(card["note"], style={"fontSize": "12px"}))
    sim_title = ", ".join(f"{n} = {_fmt(sim if sim is not None else rec)}" for n, rec, sim in card["objectives"])
    fig = figures.card_figure(card["views"], f"{run.label} #{card['k']}: {sim_title}"
                              + (f" · {summary['status']}" if summary else ""))
    if fig is not None:
        body.append(dcc.Graph(id={"type": "card-graph", "card": cid}, figure=fig, className="card-graph",
                              config={"displaylogo": False, "toImageButtonOptions": {"format": "png",
                                                                                     "filename": f"card-{cid}"}}))
    for view in card["views"]:
        if view.get("kind") == "table":
            body += [html.Div(view["title"], style={"fontSize": "12px", "fontWeight": "bold"}),
                     _table(view["columns"], view["rows"])]
    body.append(html.Div([
        html.Button("Robustness (Table 5)", id={"type": "robust", "card": cid}, className="robust-button"),
        html.Button("Export design JSON", id={"type": "export", "card": cid}, className="export-button"),
        html.Button("Download card PNG", id={"type": "png", "card": cid}, className="png-button",
                    disabled=fig is None)], style={"display": "flex", "gap": "6px", "margin": "6px 0"}))
    done = _robust_layout(card["robust"]) if card.get("robust") else None  # kept when the cards are redrawn
    body.append(dcc.Loading(html.Div(done, id={"type": "robust-out", "card": cid}, className="robust-out")))
    return html.Div(body, id=f"card-{cid}", className="design-card",
                    style={"flex": "1 1 420px", "minWidth": "420px", "border": "1px solid #ccc", "borderRadius": "6px",
                           "padding": "8px", "background": "white"})


def _robust_layout(result: dict) -> html.Div:
    names = result["objective_names"]
    counts = ", ".join(f"{n} {s}" for s, n in sorted(result["statuses"].items()))
    stats = [[stat] + ([_fmt(v) for v in result[stat]] if result[stat] is not None else ["n/a"] * len(names))
             for stat in ("mean", "median", "std")]
    cases = [[f"{c['factor']:+.1f}", c["status"], *c["objectives"]] for c in result["cases"]]
    return html.Div([
        html.Div(f"20 initial states x(0)(1 ± 0.1k), k = 1..10: {counts}; statistics over the "
                 f"{result['completed']} completed", style={"fontSize": "12px"}),
        _table(["", *names], stats, className="robust-summary"),
        html.Details([html.Summary("each case", style={"fontSize": "12px"}),
                      _table(["change", "status", *names], cases)])])


# -- the app ----------------------------------------------------------------------------------
def create_app(run_dirs, *, refresh_ms: int = REFRESH_MS, warm: bool = True) -> Dash:
    """The explorer over the run directories ``run_dirs`` (a Dash app; ``app.server`` is Flask)."""
    explorer = Explorer([Path(p) for p in run_dirs])
    empty_assets = Path(__file__).with_name("no-assets")  # no user assets, nothing from a CDN
    app = Dash(__name__, title="mechatron explore", serve_locally=True, assets_folder=str(empty_assets),
               include_assets_files=False, update_title=None, suppress_callback_exceptions=True)
    app.explorer = explorer
    server = app.server

    @server.route("/files/<int:r>/<path:name>")
    def run_file(r: int, name: str):
        if not 0 <= r < len(explorer.runs) or name not in SERVED_FILES:
            abort(404, description="only run.json, pareto.csv, history.csv, best.json and front.png of the runs "
                                   "given are served")
        run_dir = explorer.runs[r].path.resolve()
        path = (run_dir / name).resolve()
        if path.parent != run_dir or not path.is_file():
            abort(404, description=f"no {name} in this run")
        return send_file(path, as_attachment=name.endswith((".csv", ".json")))

    @server.route("/files/<path:anything>")
    def not_a_run_file(anything: str):
        abort(404, description="only /files/RUN/NAME of the runs given is served")

    def layout():
        explorer.refresh()
        names = explorer.objective_names()
        x0 = names[0] if len(names) >= 2 else figures.MEMBER
        y0 = names[1] if len(names) >= 2 else (names[0] if names else "")
        axis_options = ([figures.MEMBER] if any(len(r.objective_names) == 1 for r in explorer.runs) else []) + names
        front, _ = explorer.front(x0, y0, ["x", "y"], None, {})
        return html.Div([
            html.H2("mechatron explore", style={"margin": "4px 0"}),
            html.Div(_run_status(explorer), id="run-status"),
            html.Div([
                html.Div(["x ", dcc.Dropdown(axis_options, x0, id="x-axis", clearable=False, style={"width": "160px"})]),
                html.Div(["y ", dcc.Dropdown(names, y0, id="y-axis", clearable=False, style={"width": "160px"})]),
                dcc.Checklist([{"label": " log x", "value": "x"}, {"label": " log y", "value": "y"}], ["x", "y"],
                              id="log-axes", inline=True),
                html.Div(["pseudo-weights ", dcc.Input(id="weights", type="text", debounce=True,
                                                       placeholder="equal", style={"width": "90px"})]),
                html.Div(_filters(explorer), style=_STYLE_ROW, id="filters"),
            ], style={**_STYLE_ROW, "alignItems": "center", "margin": "6px 0"}),
            html.Div(id="control-message", style={"color": "#b00"}),
            html.Div([
                html.Div(dcc.Graph(id="front", figure=front,
                                   config={"displaylogo": False}), style={"flex": "3 1 560px"}),
                html.Div(dcc.Graph(id="history", figure=figures.history_figure(explorer.runs),
                                   config={"displaylogo": False}), style={"flex": "2 1 380px"}),
            ], style=_STYLE_ROW),
            html.Div(id="cards", style={**_STYLE_ROW, "marginTop": "8px"}),
            dcc.Store(id="card-ids", data=[]),
            dcc.Store(id="versions", data=[run.version for run in explorer.runs]),
            dcc.Download(id="download"),
            dcc.Interval(id="tick", interval=refresh_ms),
        ], style={"fontFamily": "sans-serif", "margin": "8px"})

    app.layout = layout  # built at each page load: the runs as they are now

    @app.callback(Output("versions", "data"), Output("run-status", "children"), Input("tick", "n_intervals"),
                  State("versions", "data"))
    def follow(_, versions):
        explorer.refresh()
        now = [run.version for run in explorer.runs]
        if now == versions:
            return no_update, no_update
        return now, _run_status(explorer)

    @app.callback(Output("front", "figure"), Output("history", "figure"), Output("control-message", "children"),
                  Input("versions", "data"), Input("x-axis", "value"), Input("y-axis", "value"),
                  Input("log-axes", "value"), Input("weights", "value"),
                  Input({"type": "fmin", "name": ALL}, "value"), Input({"type": "fmax", "name": ALL}, "value"),
                  State({"type": "fmin", "name": ALL}, "id"), prevent_initial_call=True)
    def draw(_, xname, yname, logs, weights, lows, highs, ids):
        filters = {i["name"]: (lo, hi) for i, lo, hi in zip(ids, lows, highs)}
        front, message = explorer.front(xname, yname, logs, weights, filters)
        history = figures.history_figure(explorer.runs) if ctx.triggered_id == "versions" else no_update
        return front, history, message

    @app.callback(Output("cards", "children"), Output("card-ids", "data"), Input("front", "clickData"),
                  Input({"type": "close", "card": ALL}, "n_clicks"), State("card-ids", "data"),
                  prevent_initial_call=True)
    def cards(click, _, ids):
        ids = list(ids or [])
        trigger = ctx.triggered_id
        if isinstance(trigger, dict) and trigger.get("type") == "close":
            if not ctx.triggered[0]["value"]:
                return no_update, no_update  # a card was drawn, not closed
            ids = [i for i in ids if i != trigger["card"]]
        elif trigger == "front" and click and click.get("points"):
            point = click["points"][0]
            custom = point.get("customdata") or []
            try:
                r, k = int(custom[0]), int(custom[1])
                if not 0 <= r < len(explorer.runs):
                    raise IndexError(f"no run {r}")
                cid = explorer.open_card(r, k, [float(v) for v in custom[2:]])
            except (IndexError, ValueError, TypeError) as error:
                return [html.Div(f"cannot open a card: {error}", className="card-error")] + [
                    explorer.card_layout(i) for i in ids], ids
            ids = (ids + [cid])[-MAX_CARDS:]
        else:
            return no_update, no_update
        return [explorer.card_layout(i) for i in ids if i in explorer.cards], ids

    @app.callback(Output({"type": "robust-out", "card": MATCH}, "children"),
                  Input({"type": "robust", "card": MATCH}, "n_clicks"), prevent_initial_call=True)
    def robust(n):
        cid = ctx.triggered_id["card"]
        if not n or cid not in explorer.cards:
            return no_update
        card = explorer.cards[cid]
        try:
            card["robust"] = robustness(explorer.runs[card["run"]].problem(), card["x"])
            card.pop("layout", None)
            return _robust_layout(card["robust"])
        except Exception as error:
            return html.Div(f"robustness check failed: {type(error).__name__}: {error}", style={"color": "#b00"})

    @app.callback(Output("download", "data"), Input({"type": "export", "card": ALL}, "n_clicks"),
                  prevent_initial_call=True)
    def export(clicks):
        trigger = ctx.triggered_id
        if not isinstance(trigger, dict) or not ctx.triggered[0]["value"] or trigger["card"] not in explorer.cards:
            return no_update  # a card was drawn, not exported
        name, text = explorer.design_file(trigger["card"])
        return {"content": text, "filename": name, "type": "application/json"}

    app.clientside_callback(
        """function(n, id) {
            if (!n) { return window.dash_clientside.no_update; }
            const holder = document.getElementById(JSON.stringify({card: id.card, type: "card-graph"}));
            const plot = holder && holder.querySelector('.js-plotly-plot');
            if (plot) { Plotly.downloadImage(plot, {format: 'png', filename: 'card-' + id.card,
                                                    width: 1000, height: plot.offsetHeight * 1000 / plot.offsetWidth}); }
            return String(n);
        }""",
        Output({"type": "png", "card": MATCH}, "title"), Input({"type": "png", "card": MATCH}, "n_clicks"),
        State({"type": "png", "card": MATCH}, "id"), prevent_initial_call=True)

    if warm:
        threading.Thread(target=_warm, args=(explorer,), daemon=True).start()
    return app


def _warm(explorer: Explorer) -> None:
    """Compute the default picks, then compile each run's recording kernel, in the background
    (errors surface on the cards)."""
    names = explorer.objective_names()
    if len(names) >= 2:
        explorer.front(names[0], names[1], ["x", "y"], None, {})
    done = set()
    for run in explorer.runs:
        try:
            problem = run.problem()
        except Exception:
            continue
        key = type(problem).__name__
        if key in done:
            continue
        done.add(key)
        x = run.X[0] if len(run.X) else np.asarray(getattr(problem, "xl", []), dtype=float)
        try:
            warm_up(problem, x)
        except Exception:
            pass


def serve(run_dirs, host: str = "127.0.0.1", port: int = 8050, refresh_ms: int = REFRESH_MS) -> None:
    """Serve the explorer until interrupted."""
    app = create_app(run_dirs, refresh_ms=refresh_ms)
    app.run(host=host, port=port, debug=False)
