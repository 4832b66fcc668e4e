"""Plotly figures of the explorer: the fronts, the run histories and design-card views."""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#7f7f7f",
           "#bcbd22")
MEMBER = "front member"  # the x axis of a single-objective front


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


def front_figure(runs, xname: str, yname: str, log_x: bool, log_y: bool, filters: dict, picks: dict) -> go.Figure:
    """The fronts of ``runs`` (RunView list) in the plane (xname, yname), one colour per run.

    Each point's ``customdata`` is ``[run index, front member]``; ``picks`` {run index:
    {label: [members]}} are marked on top (knee, pseudo-weights)."""
    fig = go.Figure()
    for r, run in enumerate(runs):
        names = run.objective_names
        if not len(run.F) or yname not in names or (xname != MEMBER and xname not in names):
            continue
        keep = np.flatnonzero(visible(run.F, names, filters))
        F = run.F[keep]
        xs = keep.astype(float) if xname == MEMBER else F[:, names.index(xname)]
        ys = F[:, names.index(yname)]
        hover = "<br>".join(f"{n} = %{{customdata[{2 + k}]:.6g}}" for k, n in enumerate(names))
        custom = np.column_stack([np.full(len(keep), r), keep, F])
        fig.add_trace(go.Scatter(x=xs.tolist(), y=ys.tolist(), mode="markers",  # lists: exact values in the page name=f"{run.label} ({len(keep)})",
                                 marker=dict(color=colour(r), size=7, opacity=0.8), customdata=custom,
                                 hovertemplate=f"<b>{run.label}</b> #%{{customdata[1]}}<br>{hover}<extra></extra>",
                                 meta={"run": r, "role": "front"}))
        for label, members in (picks.get(r) or {}).items():
            members = [m for m in members if m in set(keep.tolist())]
            if not members:
                continue
            Fm = run.F[members]
            fig.add_trace(go.Scatter(
                x=np.asarray(members, dtype=float) if xname == MEMBER else Fm[:, names.index(xname)],
                y=Fm[:, names.index(yname)], mode="markers", name=f"{run.label}: {label}",
                marker=dict(color=colour(r), size=15, symbol="diamond-open" if "knee" in label else "star-open",
                            line=dict(width=2.5)),
                customdata=np.column_stack([np.full(len(members), r), members, Fm]),
                hovertemplate=f"<b>{run.label}</b> {label} #%{{customdata[1]}}<extra></extra>",
                meta={"run": r, "role": label}))
    fig.update_layout(margin=dict(l=60, r=10, t=30, b=50), clickmode="event", hovermode="closest",
                      legend=dict(orientation="h", y=-0.18), uirevision="front", height=480,
                      title=dict(text="feasible non-dominated designs (click a point for its card)", font_size=13))
    fig.update_xaxes(title_text=xname, type="log" if log_x and xname != MEMBER else "linear")
    fig.update_yaxes(title_text=yname, type="log" if log_y else "linear")
    return fig


HISTORY_PANELS = (("archive_size", "archive size"), ("feasible_fraction", "feasible share"),
                  ("evaluations", "evaluations"))


def history_figure(runs) -> go.Figure:
    """Archive size, feasible share and evaluations over the generations of each run."""
    fig = make_subplots(rows=len(HISTORY_PANELS), cols=1, shared_xaxes=True, vertical_spacing=0.05)
    for r, run in enumerate(runs):
        h = run.history
        if "generation" not in h:
            continue
        for row, (column, _) in enumerate(HISTORY_PANELS, start=1):
            if column in h:
                fig.add_trace(go.Scatter(x=h["generation"], y=h[column], mode="lines", name=run.label,
                                         legendgroup=run.label, showlegend=row == 1,
                                         line=dict(color=colour(r), width=1.5)), row=row, col=1)
    for row, (_, label) in enumerate(HISTORY_PANELS, start=1):
        fig.update_yaxes(title_text=label, row=row, col=1)
    fig.update_xaxes(title_text="generation", row=len(HISTORY_PANELS), col=1)
    fig.update_layout(margin=dict(l=60, r=10, t=30, b=40), height=480, uirevision="history",
                      legend=dict(orientation="h", y=-0.15), title=dict(text="run history", font_size=13))
    return fig


def card_figure(views: list[dict], title: str) -> go.Figure | None:
    """One figure with a panel per ``"lines"`` view (None if there is none)."""
    lines = [v for v in views if v.get("kind") == "lines"]
    if not lines:
        return None
    cols = 2 if len(lines) > 1 else 1
    rows = (len(lines) + cols - 1) // cols
    fig = make_subplots(rows=rows, cols=cols, subplot_titles=[v["title"] for v in lines],
                        vertical_spacing=0.12 if rows > 1 else 0.1, horizontal_spacing=0.14)
    for n, view in enumerate(lines):
        row, col = n // cols + 1, n % cols + 1
        for k, s in enumerate(view["series"]):
            fig.add_trace(go.Scatter(
                x=s["x"], y=s["y"], mode="lines", name=s["name"], showlegend=False,
                line=dict(width=1.2, dash="dash" if s["dash"] else "solid",
                          color="black" if s["dash"] and not s["fill"] else colour(k if not s["fill"] else k // 2)),
                fill="toself" if s["fill"] else None, opacity=0.9,
                hovertemplate=f"{s['name']}<br>%{{x:.4g}}, %{{y:.4g}}<extra></extra>"), row=row, col=col)
        for h in view.get("hlines") or []:
            fig.add_hline(y=h["y"], line=dict(color="grey", dash="dot", width=1), row=row, col=col)
        axis = n + 1
        fig.update_xaxes(title_text=view["xlabel"], row=row, col=col)
        fig.update_yaxes(title_text=view["ylabel"], row=row, col=col)
        if view.get("equal"):
            fig.update_yaxes(scaleanchor=f"x{'' if axis == 1 else axis}", scaleratio=1, row=row, col=col)
    fig.update_layout(title=dict(text=title, font_size=12), height=330 * rows + 60,
                      margin=dict(l=55, r=10, t=70, b=40))
    fig.update_annotations(font_size=11)
    return fig
