"""The explorer's Dash app: fronts, histories, design cards, exports (``mechatron explore``).

Every script and style sheet is served by the installed packages (``serve_locally``; no
CDN, no assets folder). Requests name only run and front-member indices; the only files
served are :data:`~mechatron.explore.runs.SERVED_FILES` of the run directories given, and
the only problems built are those the runs recorded (the registry or pymoo's test problems).
Requests are checked first (:mod:`mechatron.explore.guard`): the Host header, the body size,
each callback's body and values; what is refused gets a one-line 4xx.
"""

from __future__ import annotations

import itertools
import json
import logging
import math
import os
import secrets
import threading
from collections import OrderedDict
from pathlib import Path

import numpy as np
from dash import ALL, MATCH, Dash, Input, Output, State, ctx, dcc, html, no_update
from flask import Response, abort, request, send_file
from werkzeug.exceptions import HTTPException

from mechatron.experiments.runner import BEST, run_design
from mechatron.explore import figures
from mechatron.explore.cards import design_card, robustness, warm_up
from mechatron.explore.guard import (MAX_BODY_BYTES, MAX_TEXT, BadCallback, StaleCard, allowed_hosts,
                                     check_callback_body, host_allowed)
from mechatron.explore.runs import PICKS_SPACE, SERVED_FILES, RunView, mcdm_picks, parse_weights
from mechatron.io import validate_design

REFRESH_MS = 2000
MAX_CARDS = 3  # cards side by side in the page
MAX_CACHED_CARDS = 24
"""Cards the server keeps (least recently used dropped first): a page left open, or a flood of
card requests, holds the server to this many (a 3-DOF card with its layout: about 0.13 MB)."""
CALLBACK_PATH = "/_dash-update-component"
_STYLE_ROW = {"display": "flex", "gap": "12px", "flexWrap": "wrap", "alignItems": "flex-start"}
_CELL = {"padding": "2px 8px", "borderBottom": "1px solid #ddd", "fontSize": "12px", "textAlign": "left"}


def _fmt(value) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    return str(value)


def _count(n: int, noun: str) -> str:
    """``"1 design"``, ``"2 designs"``."""
    return f"{n:,} {noun}" + ("" if n == 1 else "s")


def _table(columns, rows, **kwargs) -> html.Table:
    return html.Table([html.Thead(html.Tr([html.Th(c, style=_CELL) for c in columns])),
                       html.Tbody([html.Tr([html.Td(_fmt(v), style=_CELL) for v in row]) for row in rows])],
                      style={"borderCollapse": "collapse", "marginBottom": "6px"}, **kwargs)


class Explorer:
    """State of one explorer: the runs, the cards opened, their cache."""

    def __init__(self, run_dirs, max_cards: int = MAX_CACHED_CARDS):
        self.runs = [RunView(p, label=self._label(p, run_dirs)) for p in run_dirs]
        self.cards: OrderedDict[str, dict] = OrderedDict()  # card id -> card, least recently used first
        self.max_cards = int(max_cards)
        self.token = secrets.token_hex(4)  # card ids of this start ("<token>-<n>"): a stale tab's are refused
        self._picks: dict = {}
        self._ids = itertools.count(1)
        self._issued = 0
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

    def axis_options(self) -> tuple[list[str], list[str]]:
        """The names the x and y axes may take (x also "front member" when a run has one objective)."""
        names = self.objective_names()
        return ([figures.MEMBER] if any(len(r.objective_names) == 1 for r in self.runs) else []) + names, names

    def front(self, xname, yname, logs, weights, filters: dict) -> tuple[dict, str]:
        """The front figure and a message (bad pseudo-weights, a log axis turned off), picks
        cached per run state."""
        message, picks = "", {}
        key_filters = tuple(sorted((n, lo, hi) for n, (lo, hi) in filters.items()))
        logs = logs or []
        log_x, log_y, note = figures.log_axes(self.runs, xname, yname, "x" in logs, "y" in logs, filters)
        notes = [note] if note else []
        for name, (lo, hi) in filters.items():
            if lo is not None and hi is not None and lo > hi:
                notes.append(f"filter {name}: min {lo:g} > max {hi:g}, so no design passes; swap them")
        for run in self.runs:
            shown = [n for n in (xname, yname) if n != figures.MEMBER and n]
            lacking = [n for n in shown if n not in run.objective_names]
            if len(run.F) and lacking:
                notes.append(f"{run.label} is not drawn in this plane: it has no {' or '.join(lacking)} (its "
                             f"objectives: {', '.join(run.objective_names)}"
                             + ("; choose x = front member" if len(run.objective_names) == 1 else "") + ")")
        note = "; ".join(notes)
        for r, run in enumerate(self.runs):
            if not len(run.F):
                continue
            try:
                w = parse_weights(weights, run.F.shape[1])
            except ValueError as error:
                message, w = str(error), None
            log = tuple((n == xname and log_x) or (n == yname and log_y) for n in run.objective_names)
            key = (r, run.version, key_filters, None if w is None else tuple(w), log)
            if key not in self._picks:
                keep = np.flatnonzero(figures.visible(run.F, run.objective_names, filters))
                self._picks[key] = {label: [int(keep[m]) for m in members]
                                    for label, members in mcdm_picks(run.F[keep], w, log).items()}
                if len(self._picks) > 256:
                    self._picks.pop(next(iter(self._picks)))
            picks[r] = self._picks[key]
        message = "; ".join(m for m in (message, note) if m)
        return figures.front_figure(self.runs, xname, yname, log_x, log_y, filters, picks), message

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
        return self._build_card(r, x, F, {"k": k, "row": row, "source": run.source,
                                          "what": f"member {k} (row {row} of {run.source})",
                                          "origin": f"member {k} (row {row}) of {run.path} from {run.source}",
                                          "file": f"member{k}"})

    def open_best_card(self, r: int) -> str:
        """A card for the best design of single-objective run ``r`` (its ``best.json``, feasible or
        not); returns its id. IndexError if the run has none."""
        if not (isinstance(r, int) and 0 <= r < len(self.runs)) or self.runs[r].best is None:
            raise IndexError(f"run {r!r} has no best design ({BEST}) to open")
        run = self.runs[r]
        best = run.best
        x, F = np.array(best["x"], dtype=float), np.array(best["F"], dtype=float)
        return self._build_card(r, x, F, {"k": "best", "row": 0, "source": BEST,
                                          "what": f"best design ({BEST}: {best['status']})",
                                          "origin": f"the best design ({best['status']}) of {run.path} from {BEST}",
                                          "file": "best"})

    def _build_card(self, r: int, x, F, fields: dict) -> str:
        """Simulate design ``x`` (n_var,) of run ``r`` (objectives ``F`` (n_obj,)) into a card with
        ``fields`` (k, row, source, what, origin, file), cache it (LRU) and return its new id."""
        run = self.runs[r]
        card = {"run": r, "x": x, "F": F, "error": "", **fields}
        try:
            card.update(design_card(run.problem(), x, F))
            card["note"] = "; ".join(n for n in (card.get("note", ""), run.kernel_note()) if n)
        except Exception as error:  # a card that cannot be built says why, the page goes on
            card.update(objectives=[(n, float(f), None) for n, f in zip(run.objective_names, F)], summary=None,
                        views=[], note="", error=f"cannot simulate this design: {type(error).__name__}: {error}")
        with self._lock:
            cid = f"{self.token}-{next(self._ids)}"
            self._issued += 1
            self.cards[cid] = card
            while len(self.cards) > self.max_cards:
                self.cards.popitem(last=False)  # the least recently used
        return cid

    def card(self, cid) -> dict | None:
        """Card ``cid`` (marked as just used), or None if it was dropped from the cache.
        StaleCard if this server never issued ``cid`` (a tab from an earlier start)."""
        with self._lock:
            if cid in self.cards:
                self.cards.move_to_end(cid)
                return self.cards[cid]
            prefix, _, n = cid.partition("-") if isinstance(cid, str) else ("", "", "")
            if prefix != self.token or not n.isdigit() or not 0 < int(n) <= self._issued:
                raise StaleCard("card ids of this page are not from this server (it was restarted since the page "
                                "was loaded): reload the page")
            return None

    def card_layout(self, cid) -> html.Div:
        """Card ``cid`` drawn (built once, again after its robustness check); a note if it was dropped."""
        card = self.card(cid)
        if card is None:
            return html.Div(f"this card was dropped from the server's memory (it keeps the {self.max_cards} most "
                            "recent): click its point again", className="card-error", id=f"card-{cid}")
        if "layout" not in card:
            card["layout"] = _card_layout(self, cid, card)
        return card["layout"]

    def design_file(self, cid) -> tuple[str, str]:
        """(file name, JSON text) of card ``cid``'s design, as ``mechatron evaluate --design`` reads it."""
        card = self.card(cid)
        if card is None:
            raise KeyError(f"card {cid} was dropped from the server's memory: click its point again")
        run = self.runs[card["run"]]
        objectives = ", ".join(f"{n} = {f!r}" for n, f in zip(run.objective_names, card["F"].tolist()))
        note = f"{card['origin']} ({objectives})"
        options = {k: v for k, v in run.info["config"].get("problem_options", {}).items() if k != "variant"}
        if options:
            note += f"; the run's problem options {json.dumps(options)} are not part of a design file"
        design = validate_design(run_design(run.info, card["x"], note), "design")
        return f"{run.label}-{card['file']}.json", json.dumps(design, indent=2) + "\n"


# -- layout pieces ---------------------------------------------------------------------------
def _run_status(explorer: Explorer) -> list:
    items = []
    for r, run in enumerate(explorer.runs):
        parts = [html.Span("●", style={"color": figures.colour(r), "fontSize": "18px", "marginRight": "6px"}),
                 html.B(run.label), f" · {run.status}"]
        if run.info is not None:
            c = run.info["config"]
            parts.append(f" · {c.get('algorithm')} on {c.get('problem')} · {_count(len(run.F), 'design')}"
                         + (f" from {run.source}" if run.source else ""))
            parts += [html.A(name, href=f"/files/{r}/{name}", style={"marginLeft": "8px"})
                      for name in ("pareto.csv", "history.csv", "run.json") if (run.path / name).exists()]
            if run.best is not None:
                parts.append(html.Button(f"card of the best design ({BEST})", id={"type": "best", "run": r},
                                         className="best-button", style={"marginLeft": "8px"}))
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


def _card_layout(explorer: Explorer, cid: str, card: dict) -> html.Div:
    run = explorer.runs[card["run"]]
    title = f"{run.label} · {card['what']}"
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
    cases = [[f"{c['factor']:+.1f}", c["status"], *(["failed"] * len(names) if c["status"] == "failed"
                                                      else c["objectives"])] for c in result["cases"]]
    return html.Div([
        html.Div(f"20 initial states x(0)(1 ± 0.1k), k = 1..10: {counts}; statistics over the "
                 f"{result['completed']} completed", style={"fontSize": "12px"}),
        _table(["", *names], stats, className="robust-summary"),
        html.Details([html.Summary("each case", style={"fontSize": "12px"}),
                      _table(["change", "status", *names], cases)])])


# -- the app ----------------------------------------------------------------------------------
def _number(value) -> bool:
    return value is None or (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value))


def _clicks(value) -> bool:
    return value is None or (isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 2 ** 53)


def _refusal(code: int, text: str) -> Response:
    """A one-line plain-text answer (never the request's own text)."""
    return Response(text.splitlines()[0][:500] + "\n", status=code, mimetype="text/plain")


def create_app(run_dirs, *, refresh_ms: int = REFRESH_MS, warm: bool = True, host: str = "127.0.0.1",
               port: int | None = None, allow_hosts=(), max_cards: int = MAX_CACHED_CARDS) -> Dash:
    """The explorer over the run directories ``run_dirs`` (a Dash app; ``app.server`` is Flask).

    ``host``, ``port``: the address it will be bound to; requests whose Host header names
    another (:func:`~mechatron.explore.guard.allowed_hosts`, plus ``allow_hosts``; any port when
    ``port`` is None) are refused. ``max_cards``: the cards kept in memory."""
    explorer = Explorer([Path(p) for p in run_dirs], max_cards=max_cards)
    empty_assets = Path(__file__).with_name("no-assets")  # no user assets, nothing from a CDN
    app = Dash(__name__, title="mechatron explore", serve_locally=True, assets_folder=str(empty_assets),
               include_assets_files=False, update_title=None, suppress_callback_exceptions=True)
    app.explorer = explorer
    server = app.server
    server.config["MAX_CONTENT_LENGTH"] = MAX_BODY_BYTES  # larger bodies (chunked ones too) get 413
    hosts = allowed_hosts(host, allow_hosts)
    log = logging.getLogger("mechatron.explore")

    @server.before_request
    def guard():
        if not host_allowed(request.headers.get("Host", ""), hosts, port):
            return _refusal(400, "refused: the Host header does not name this server (allowed: "
                            + ", ".join(sorted(hosts)[:6]) + (f" at port {port}" if port else "")
                            + "); open the address `mechatron explore` printed, or add --allow-host")
        if request.content_length is not None and request.content_length > MAX_BODY_BYTES:
            return _refusal(413, f"refused: the request body is larger than {MAX_BODY_BYTES} bytes")
        if request.method == "POST" and request.path == CALLBACK_PATH:
            try:
                body = request.get_json()  # cached: Dash reads the same
            except HTTPException:
                raise
            except Exception:  # e.g. nesting too deep to parse
                raise BadCallback("callback request: the body is not JSON this server can read") from None
            check_callback_body(body, app.callback_map)
        return None

    @server.errorhandler(HTTPException)
    def refused(error: HTTPException):
        return _refusal(error.code or 400, f"{error.code} {error.name}: {error.description}")

    @server.errorhandler(Exception)
    def unforeseen(error: Exception):
        if isinstance(error, HTTPException):
            return refused(error)
        log.exception("explorer request %s failed", request.path)
        if request.path == CALLBACK_PATH:  # a body the checks did not foresee
            return _refusal(400, f"400 Bad Request: callback request: it could not be processed "
                                 f"({type(error).__name__}); reload the page")
        return _refusal(500, f"500 Internal Server Error: {type(error).__name__} (see the server's log)")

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
        x_options, names = explorer.axis_options()
        x0 = names[0] if len(names) >= 2 else figures.MEMBER
        y0 = names[1] if len(names) >= 2 else (names[0] if names else "")
        front, message = explorer.front(x0, y0, ["x", "y"], None, {})
        return html.Div([
            html.H2("mechatron explore", style={"margin": "4px 0"}),
            html.Div(_run_status(explorer), id="run-status"),
            html.Div([
                html.Div(["x ", dcc.Dropdown(x_options, x0, id="x-axis", clearable=False, style={"width": "160px"})]),
                html.Div(["y ", dcc.Dropdown(names, y0, id="y-axis", clearable=False, style={"width": "160px"})]),
                dcc.Checklist([{"label": " log x", "value": "x"}, {"label": " log y", "value": "y"}], ["x", "y"],
                              id="log-axes", inline=True),
                html.Div(["pseudo-weights ", dcc.Input(id="weights", type="text", debounce=True,
                                                       placeholder="equal", style={"width": "90px"})]),
                html.Div(_filters(explorer), style=_STYLE_ROW, id="filters"),
            ], style={**_STYLE_ROW, "alignItems": "center", "margin": "6px 0"}),
            html.Div(message, id="control-message", style={"color": "#b00"}),
            html.Div(PICKS_SPACE, id="picks-space", style={"fontSize": "12px", "color": "#555"}),
            html.Div([
                html.Div(dcc.Graph(id="front", figure=front,
                                   config={"displaylogo": False}), style={"flex": "3 1 560px"}),
                html.Div(dcc.Graph(id="history", figure=figures.history_figure(explorer.runs),
                                   config={"displaylogo": False}), style={"flex": "2 1 380px"}),
            ], style=_STYLE_ROW),
            html.Div(id="cards", style={**_STYLE_ROW, "marginTop": "8px"}),
            dcc.Store(id="card-ids", data=[]),
            dcc.Store(id="versions", data=[run.version for run in explorer.runs]),
            dcc.Store(id="server", data=explorer.token),
            dcc.Download(id="download"),
            dcc.Interval(id="tick", interval=refresh_ms),
        ], style={"fontFamily": "sans-serif", "margin": "8px"})

    app.layout = layout  # built at each page load: the runs as they are now

    def card_ids(ids) -> list:
        """The page's card ids checked: a list of at most MAX_CARDS short strings issued by this server."""
        if ids is None:
            return []
        if not isinstance(ids, list) or len(ids) > MAX_CARDS or not all(isinstance(i, str) and len(i) <= MAX_TEXT
                                                                        for i in ids):
            raise BadCallback(f"card-ids: give a list of at most {MAX_CARDS} card ids")
        for i in ids:
            explorer.card(i)  # StaleCard for ids of an earlier start
        return ids

    @app.callback(Output("versions", "data"), Output("run-status", "children"), Input("tick", "n_intervals"),
                  State("versions", "data"), State("server", "data"))
    def follow(n, versions, token):
        if not _clicks(n) or not (versions is None or (isinstance(versions, list) and len(versions) <= 1000)):
            raise BadCallback("tick/versions: give a count and a list of run versions")
        if token != explorer.token:
            return no_update, [html.Div("the explorer was restarted since this page was loaded: reload the page",
                                        className="run-message", style={"color": "#b00"})]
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
        x_options, names = explorer.axis_options()
        if xname not in x_options + [figures.MEMBER] or yname not in names + [""]:  # "": no run named any yet
            raise BadCallback(f"x-axis/y-axis: give objective names of these runs ({', '.join(x_options)[:MAX_TEXT]})")
        if not (logs is None or (isinstance(logs, list) and len(logs) <= 2 and all(v in ("x", "y") for v in logs))):
            raise BadCallback("log-axes: give a list of 'x' and 'y'")
        if not (weights is None or _number(weights) or (isinstance(weights, str) and len(weights) <= MAX_TEXT)):
            raise BadCallback(f"weights: give at most {MAX_TEXT} characters, e.g. 0.3, 0.7")
        if not (len(lows) == len(highs) == len(ids) and all(_number(v) for v in lows + highs)
                and all(isinstance(i, dict) and i.get("name") in names for i in ids)):
            raise BadCallback("fmin/fmax: give a finite number or nothing per objective filter")
        filters = {i["name"]: (lo, hi) for i, lo, hi in zip(ids, lows, highs)}
        front, message = explorer.front(xname, yname, logs, None if weights is None else str(weights), filters)
        history = figures.history_figure(explorer.runs) if ctx.triggered_id == "versions" else no_update
        return front, history, message

    @app.callback(Output("cards", "children"), Output("card-ids", "data"), Input("front", "clickData"),
                  Input({"type": "close", "card": ALL}, "n_clicks"), Input({"type": "best", "run": ALL}, "n_clicks"),
                  State("card-ids", "data"), prevent_initial_call=True)
    def cards(click, closes, bests, ids):
        ids = card_ids(ids)
        if not all(_clicks(v) for v in closes + bests):
            raise BadCallback("close/best: n_clicks must be counts")
        trigger = ctx.triggered_id
        if isinstance(trigger, dict) and trigger.get("type") == "close":
            if not ctx.triggered[0]["value"]:
                return no_update, no_update  # a card was drawn, not closed
            ids = [i for i in ids if i != trigger["card"]]
        elif isinstance(trigger, dict) and trigger.get("type") == "best":
            if not ctx.triggered[0]["value"]:
                return no_update, no_update  # the button was drawn, not clicked
            try:
                cid = explorer.open_best_card(trigger["run"])
            except IndexError as error:
                return [html.Div(f"cannot open a card: {error}", className="card-error")] + [
                    explorer.card_layout(i) for i in ids], ids
            ids = (ids + [cid])[-MAX_CARDS:]
        elif trigger == "front" and click is not None:
            points = click.get("points") if isinstance(click, dict) else None
            if not (isinstance(points, list) and points and isinstance(points[0], dict)):
                raise BadCallback("front.clickData: give {'points': [{'customdata': [run, member, objectives...]}]}")
            custom = points[0].get("customdata")
            if not (isinstance(custom, list) and 2 <= len(custom) <= 2 + 100 and all(
                    _number(v) and v is not None for v in custom)):
                raise BadCallback("front.clickData: customdata must be [run, member, objectives...] (numbers)")
            try:
                r, k = int(custom[0]), int(custom[1])
                if not 0 <= r < len(explorer.runs):
                    raise IndexError(f"no run {r} (there are {len(explorer.runs)})")
                cid = explorer.open_card(r, k, [float(v) for v in custom[2:]])
            except (IndexError, ValueError, TypeError) as error:
                return [html.Div(f"cannot open a card: {error}", className="card-error")] + [
                    explorer.card_layout(i) for i in ids], ids
            ids = (ids + [cid])[-MAX_CARDS:]
        else:
            return no_update, no_update
        return [explorer.card_layout(i) for i in ids], ids

    @app.callback(Output({"type": "robust-out", "card": MATCH}, "children"),
                  Input({"type": "robust", "card": MATCH}, "n_clicks"), prevent_initial_call=True)
    def robust(n):
        if not _clicks(n):
            raise BadCallback("robust: n_clicks must be a count")
        cid = ctx.triggered_id["card"]
        card = explorer.card(cid)
        if not n:
            return no_update
        if card is None:
            return html.Div("this card was dropped from the server's memory: click its point again",
                            style={"color": "#b00"})
        try:
            card["robust"] = robustness(explorer.runs[card["run"]].problem(), card["x"])
            card.pop("layout", None)
            return _robust_layout(card["robust"])
        except Exception as error:
            return html.Div(f"robustness check failed: {type(error).__name__}: {error}", style={"color": "#b00"})

    @app.callback(Output("download", "data"), Input({"type": "export", "card": ALL}, "n_clicks"),
                  prevent_initial_call=True)
    def export(clicks):
        if not all(_clicks(v) for v in clicks):
            raise BadCallback("export: n_clicks must be counts")
        trigger = ctx.triggered_id
        if not isinstance(trigger, dict) or not ctx.triggered[0]["value"]:
            return no_update  # a card was drawn, not exported
        if explorer.card(trigger["card"]) is None:
            return no_update  # dropped from memory: its card says so when redrawn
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


def serve(run_dirs, host: str = "127.0.0.1", port: int = 8050, refresh_ms: int = REFRESH_MS,
          allow_hosts=()) -> None:
    """Serve the explorer until interrupted (answering only requests that name ``host:port``)."""
    app = create_app(run_dirs, refresh_ms=refresh_ms, host=host, port=port, allow_hosts=allow_hosts)
    app.run(host=host, port=port, debug=False)
