"""Plotly figures of the explorer: the fronts, the run histories and design-card views."""

from __future__ import annotations

import numpy as np

from mechatron.problems.base import CLIP

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#7f7f7f",
           "#bcbd22")
MEMBER = "front member"  # the x axis of a single-objective front
GL_POINTS = 500  # a front of more points is drawn with WebGL (fast), fewer as SVG (each point an element)


def colour(k: int) -> str:
    return COLOURS[k % len(COLOURS)]


def visible(F: np.ndarray, names: list[str], filters: dict) -> np.ndarray:
    """(n,) bool: the points of ``F`` (n, m) inside ``filters`` {name: (low or None, high or None)}."""
    keep = np.ones(len(F), dtype=bool)
    for k, name in enumerate(names):
        low, high = filters.get(name, (None, None))
        if low is not None:
            keep &= F[:, k] >= low
        if high is not None:
            keep &= F[:, k] <= high
    return keep


def log_axes(runs, xname: str, yname: str, log_x: bool, log_y: bool, filters: dict) -> tuple[bool, bool, str]:
    """Whether each axis of the front plane may be logarithmic: only where every value shown on
    it is positive. Returns (log x, log y, a note saying which log axis was turned off and why, or "")."""
    notes, out = [], []
    for name, wanted in ((xname, log_x), (yname, log_y)):
        values = [run.F[visible(run.F, run.objective_names, filters), run.objective_names.index(name)]
                  for run in runs if len(run.F) and name in run.objective_names]
        values = np.concatenate(values) if values else np.zeros(0)
        positive = name != MEMBER and bool(np.all(values > 0))
        if wanted and name != MEMBER and not positive:
            notes.append(f"{name} is shown on a linear axis: a log axis needs positive values "
                         f"(the least shown is {values.min():.6g})")
        out.append(bool(wanted and positive))
    return out[0], out[1], "; ".join(notes)


def axis_label(runs, name: str) -> str:
    """The axis title of objective ``name``: the first run's label with meaning and units
    (``run.json``'s ``objective_labels``), else the name."""
    for run in runs:
        label = getattr(run, "objective_labels", {}).get(name)
        if label:
            return label
    return name


def front_figure(runs, xname: str, yname: str, log_x: bool, log_y: bool, filters: dict, picks: dict) -> dict:
    """The fronts of ``runs`` (RunView list) in the plane (xname, yname), one colour per run
    (a plain plotly dict).

    Each point's ``customdata`` is ``[run index, front member, objectives...]``; ``picks``
    {run index: {label: [members]}} are marked on top (knee, pseudo-weights). A log axis is
    asked for with ``log_x``/``log_y`` (see :func:`log_axes`: the caller turns it off where
    values are not positive). With no point at all, the plane says "no feasible design yet"."""
    data = []
    for r, run in enumerate(runs):
        names = run.objective_names
        if not len(run.F) or yname not in names or (xname != MEMBER and xname not in names):
            continue
        keep = np.flatnonzero(visible(run.F, names, filters))
        F = run.F[keep]
        xs = keep.astype(float) if xname == MEMBER else F[:, names.index(xname)]
        hover = "<br>".join(f"{n} = %{{customdata[{2 + k}]:.6g}}" for k, n in enumerate(names))
        data.append({"type": "scattergl" if len(keep) > GL_POINTS else "scatter", "mode": "markers",
                     "name": f"{run.label} ({len(keep)})",
                     "x": xs.tolist(), "y": F[:, names.index(yname)].tolist(),  # lists: exact values in the page
                     "marker": {"color": colour(r), "size": 7, "opacity": 0.8},
                     "customdata": np.column_stack([np.full(len(keep), r), keep, F]).tolist(),
                     "hovertemplate": f"<b>{run.label}</b> #%{{customdata[1]}}<br>{hover}<extra></extra>",
                     "meta": {"run": r, "role": "front"}})
        shown = set(keep.tolist())
        for label, members in (picks.get(r) or {}).items():
            members = [m for m in members if m in shown]
            if not members:
                continue
            Fm = run.F[members]
            data.append({"type": "scatter", "mode": "markers", "name": f"{run.label}: {label}",
                         "x": members if xname == MEMBER else Fm[:, names.index(xname)].tolist(),
                         "y": Fm[:, names.index(yname)].tolist(),
                         "marker": {"color": colour(r), "size": 15, "line": {"width": 2.5, "color": colour(r)},
                                    "symbol": "diamond-open" if "knee" in label else "star-open"},
                         "customdata": np.column_stack([np.full(len(members), r), members, Fm]).tolist(),
                         "hovertemplate": f"<b>{run.label}</b> {label} #%{{customdata[1]}}<extra></extra>",
                         "meta": {"run": r, "role": label}})
    layout = {"margin": {"l": 60, "r": 10, "t": 30, "b": 50}, "clickmode": "event", "hovermode": "closest",
              "legend": {"orientation": "h", "y": -0.18}, "uirevision": "front", "height": 480,
              "title": {"text": "feasible non-dominated designs (click a point for its card)", "font": {"size": 13}},
              "xaxis": {"title": {"text": axis_label(runs, xname)}, "type": "log" if log_x and xname != MEMBER
                        else "linear"},
              "yaxis": {"title": {"text": axis_label(runs, yname)}, "type": "log" if log_y else "linear"}}
    if not any(trace["meta"]["role"] == "front" for trace in data):
        layout["annotations"] = [{"text": "no feasible design yet" if not any(len(run.F) for run in runs)
                                  else "no design inside the filters", "xref": "paper", "yref": "paper",
                                  "x": 0.5, "y": 0.5, "showarrow": False, "font": {"size": 16, "color": "#777"}}]
    return {"data": data, "layout": layout}


HISTORY_PANELS = (("best_J", "best J"), ("archive_size", "archive size"), ("feasible_fraction", "feasible share"),
                  ("evaluations", "evaluations"))
"""(history.csv column, panel title): the panels drawn, those of columns some run has
(best J: single-objective runs, hybrid and de; archive size: multi-objective runs)."""


def _history_values(column: str, values: np.ndarray) -> list:
    """(n,) values as a list for plotly, None (a gap) where not finite, or for best J where it is
    clipped or a failed design's (|J| >= CLIP: no design had a J yet)."""
    bad = ~np.isfinite(values) | ((np.abs(values) >= CLIP) if column == "best_J" else False)
    return [None if b else float(v) for v, b in zip(values, bad)]


def history_figure(runs) -> dict:
    """Best J (single-objective runs), archive size, feasible share and evaluations over the
    generations of each run, one panel each where some run has the column (a plotly dict)."""
    data = []
    panels = [(c, t) for c, t in HISTORY_PANELS if any(c in run.history for run in runs)] or list(HISTORY_PANELS[1:])
    grid = _grid(len(panels), 1, gap_y=0.05)
    layout = {"margin": {"l": 60, "r": 10, "t": 30, "b": 40}, "height": 480, "uirevision": "history",
              "legend": {"orientation": "h", "y": -0.15}, "title": {"text": "run history", "font": {"size": 13}}}
    for n, ((_, yd), (_, label)) in enumerate(zip(grid, panels)):
        axis = "" if n == 0 else str(n + 1)
        layout[f"yaxis{axis}"] = {"domain": yd, "anchor": f"x{axis}", "title": {"text": label}}
        layout[f"xaxis{axis}"] = {"anchor": f"y{axis}", "showticklabels": n == len(panels) - 1,
                                  **({"matches": "x"} if n else {})}
    layout[f"xaxis{len(panels)}"]["title"] = {"text": "generation"}
    for r, run in enumerate(runs):
        h = run.history
        if "generation" not in h:
            continue
        for n, (column, _) in enumerate(panels):
            if column in h:
                axis = "" if n == 0 else str(n + 1)
                data.append({"type": "scatter", "mode": "lines", "x": h["generation"].tolist(),
                             "y": _history_values(column, h[column]),
                             "name": run.label, "legendgroup": run.label, "showlegend": n == 0,
                             "xaxis": f"x{axis}", "yaxis": f"y{axis}", "line": {"color": colour(r), "width": 1.5}})
    return {"data": data, "layout": layout}


def _grid(n: int, cols: int, gap_x: float = 0.14, gap_y: float = 0.1) -> list[tuple[list, list]]:
    """(x domain, y domain) of panel k of an n-panel grid with ``cols`` columns, top-left first."""
    rows = (n + cols - 1) // cols
    width, height = (1 - gap_x * (cols - 1)) / cols, (1 - gap_y * (rows - 1)) / rows
    out = []
    for k in range(n):
        r, c = divmod(k, cols)
        x0, y1 = c * (width + gap_x), 1 - r * (height + gap_y)
        out.append(([x0, x0 + width], [y1 - height, y1]))
    return out


CARD_GAP_Y = 0.22
"""Vertical gap between the card's panel rows, as a share of the plot height."""


def card_figure(views: list[dict], title: str) -> dict | None:
    """One figure (a plain plotly dict: fast to build) with a panel per ``"lines"`` view (None if none).

    A view with ``hlines`` (limits) is scaled to its data, not to the limits: small torques stay
    readable, and the panel title names the dotted limit lines and says when they fall beyond the axis."""
    lines = [v for v in views if v.get("kind") == "lines"]
    if not lines:
        return None
    cols = 2 if len(lines) > 1 else 1
    rows = (len(lines) + cols - 1) // cols
    data, shapes, annotations = [], [], []
    layout = {"title": {"text": title, "font": {"size": 12}}, "height": 360 * rows + 60, "showlegend": False,
              "margin": {"l": 55, "r": 10, "t": 70, "b": 40}, "hovermode": "closest"}
    # rows apart by an x-axis title and a panel title (about 75 px of the 360 each row has)
    for n, ((xd, yd), view) in enumerate(zip(_grid(len(lines), cols, gap_y=CARD_GAP_Y if rows > 1 else 0.1), lines)):
        axis = "" if n == 0 else str(n + 1)
        xa, ya = f"x{axis}", f"y{axis}"
        layout[f"xaxis{axis}"] = {"domain": xd, "anchor": ya, "title": {"text": view["xlabel"]}}
        layout[f"yaxis{axis}"] = {"domain": yd, "anchor": xa, "title": {"text": view["ylabel"]}}
        if view.get("equal"):
            layout[f"yaxis{axis}"].update(scaleanchor=xa, scaleratio=1)
        panel_title = view["title"]
        if view.get("hlines"):  # scaled to the data, the limits drawn where they fall inside
            ys = np.concatenate([np.asarray(series["y"], dtype=float).ravel() for series in view["series"]] or
                                [np.zeros(0)])
            ys = ys[np.isfinite(ys)]
            if ys.size:
                low, high = float(ys.min()), float(ys.max())
                pad = 0.08 * (high - low) or 0.08 * max(abs(high), 1e-12)
                layout[f"yaxis{axis}"]["range"] = [low - pad, high + pad]
                outside = [h for h in view["hlines"] if not low - pad <= h["y"] <= high + pad]
                panel_title += " · dotted: " + ", ".join(h["name"] for h in view["hlines"])
                if outside:
                    panel_title += f" ({'all' if len(outside) == len(view['hlines']) else 'some'} beyond the axis)"
        annotations.append({"text": panel_title, "x": sum(xd) / 2, "y": yd[1], "xref": "paper", "yref": "paper",
                            "xanchor": "center", "yanchor": "bottom", "showarrow": False, "font": {"size": 11}})
        view_has_fill = any(item["fill"] for item in view["series"])
        for k, series in enumerate(view["series"]):
            dashed, filled = series["dash"], series["fill"]
            tone = "black" if dashed else colour(k // 2 if view_has_fill else k)
            trace = {"type": "scatter", "mode": "lines", "x": series["x"], "y": series["y"], "name": series["name"],
                     "xaxis": xa, "yaxis": ya, "line": {"width": 1.2, "dash": "dash" if dashed else "solid",
                                                        "color": tone},
                     "hovertemplate": f"{series['name']}<br>%{{x:.4g}}, %{{y:.4g}}<extra></extra>"}
            if filled:
                trace.update(fill="toself", line={"width": 1.2, "color": colour(k // 2)})
            if series.get("points"):
                trace.update(mode="markers", marker={"size": 6, "color": "white", "line": {"width": 1.2,
                                                                                       "color": "black"}})
            data.append(trace)
        for h in view.get("hlines") or []:
            shapes.append({"type": "line", "xref": f"{xa} domain", "yref": ya, "x0": 0, "x1": 1, "y0": h["y"],
                           "y1": h["y"], "line": {"color": "grey", "dash": "dot", "width": 1}})
    layout.update(shapes=shapes, annotations=annotations)
    return {"data": data, "layout": layout}
