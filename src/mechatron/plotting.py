"""Figures: closed-loop tracking (seed 000 Figs. 5-6 style) and link outlines.

Figures are built as :class:`matplotlib.figure.Figure` objects, never through
``pyplot``: no global figure state, no GUI backend needed (safe under Agg and in
threads). Save with ``path=`` (format from the extension: ``.png``, ``.pdf``, ``.svg``)
or with ``fig.savefig``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from mechatron.geometry import LinkShape, stacked_outlines

__all__ = ["check_figure_path", "plot_tracking", "plot_evaluation", "plot_five_bar", "plot_series", "plot_link_shapes",
           "plot_front", "plot_fronts", "plot_scenario_boxes", "plot_shares"]

_DEFAULT_OUTPUTS = (("X", "m"), ("Z", "m"), (r"$\phi$", "rad"))
_JOINT_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def check_figure_path(path) -> Path:
    """``path`` as a Path if a figure can be written there (checked before any work), else a
    ValueError naming the problem: an extension matplotlib cannot write, or no such directory."""
    from matplotlib.backend_bases import FigureCanvasBase

    path = Path(path)
    formats = sorted(FigureCanvasBase.get_supported_filetypes())
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in formats:
        given = f"extension {path.suffix!r}" if path.suffix else "no extension"
        raise ValueError(f"cannot write the figure {path}: {given}; valid extensions: {', '.join(formats)}")
    if not path.parent.is_dir():
        raise ValueError(f"cannot write the figure {path}: no directory {path.parent}")
    return path


def _save(fig: Figure, path) -> None:
    if path is not None:
        fig.savefig(os.fspath(path), dpi=200, bbox_inches="tight")


def _title(problem, result, i: int) -> str:
    parts = []
    for name, value in zip(getattr(problem, "objective_names", []), result.objectives[i]):
        parts.append(f"{name} = {value:.4g}" if str(result.status[i]) != "failed" else f"{name} = n/a")
    status = str(result.status[i])
    if result.failure[i]:
        status += f" ({result.failure[i]})"
    parts.append(status)
    return ",  ".join(parts)


def plot_tracking(result, problem, i: int = 0, path=None) -> Figure:
    """Tracking figure of design ``i`` of a recorded ``result`` (``record=True``).

    Panels: (a) the end-effector path in the X-Z plane against the reference, (b) the
    orientation ``phi(t)`` against its reference, (c) the joint torques ``u_j(t)`` with
    the limits ``+-u_max`` dashed. Samples after a failure are NaN and not drawn; the
    failure time is marked. Returns the figure; writes it to ``path`` if given.
    """
    _check_recorded(result, i, "plot_tracking")
    t = np.asarray(result.time, dtype=float)
    y = np.asarray(result.path[i], dtype=float)
    r = np.asarray(result.reference[i], dtype=float)
    u = np.asarray(result.torque[i], dtype=float)
    u_max = np.broadcast_to(np.asarray(problem.settings.input_limit, dtype=float), (u.shape[1],))
    labels = getattr(problem, "output_labels", None) or _DEFAULT_OUTPUTS
    if y.shape[1] < 3 or len(labels) < 3:
        labels = [(f"$y_{k + 1}$", "") for k in range(y.shape[1])]

    def axis_label(k):
        name, unit = labels[k]
        return f"{name} ({unit})" if unit else name

    fig = Figure(figsize=(10.0, 7.5))
    grid = fig.add_gridspec(2, 2, height_ratios=(1.15, 1.0))
    ax_path = fig.add_subplot(grid[0, 0])
    ax_phi = fig.add_subplot(grid[0, 1])
    ax_u = fig.add_subplot(grid[1, :])

    # (a) path in the plane of the first two outputs
    ax_path.plot(r[:, 0], r[:, 1], color="black", lw=1.2, ls="--", label="reference")
    ax_path.plot(y[:, 0], y[:, 1], color="tab:red", lw=1.0, label="end effector")
    finite = np.flatnonzero(np.all(np.isfinite(y[:, :2]), axis=1))
    if finite.size:
        ax_path.plot(*y[finite[0], :2], "o", color="tab:red", ms=4, label="start")
    ax_path.set_xlabel(axis_label(0))
    ax_path.set_ylabel(axis_label(1))
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_title(f"(a) path in the {labels[0][0]}-{labels[1][0]} plane", fontsize=10)
    ax_path.legend(fontsize=8, loc="best")
    ax_path.grid(True, alpha=0.3)

    # (b) the third output against time
    if y.shape[1] >= 3:
        ax_phi.plot(t, r[:, 2], color="black", lw=1.2, ls="--", label="reference")
        ax_phi.plot(t, y[:, 2], color="tab:red", lw=1.0, label="end effector")
        ax_phi.set_ylabel(axis_label(2))
        ax_phi.set_title(f"(b) orientation {labels[2][0]}(t)", fontsize=10)
        ax_phi.legend(fontsize=8, loc="best")
    ax_phi.set_xlabel("time (s)")
    ax_phi.set_xlim(t[0], t[-1])
    ax_phi.grid(True, alpha=0.3)

    # (c) torques and limits
    _torque_panel(ax_u, t, u, u_max, result, i, failure_axes=(ax_phi,))
    ax_u.set_title("(c) joint torques", fontsize=10)

    fig.suptitle(_title(problem, result, i), fontsize=11)
    fig.tight_layout()
    _save(fig, path)
    return fig


def _torque_panel(ax_u, t, u, u_max, result, i, failure_axes=()) -> None:
    """Torques ``u`` (T, n) against ``+-u_max``; the failure time marked on ``ax_u`` and ``failure_axes``."""
    same_limit = np.allclose(u_max, u_max[0])
    for j in range(u.shape[1]):
        colour = _JOINT_COLOURS[j % len(_JOINT_COLOURS)]
        ax_u.plot(t, u[:, j], color=colour, lw=0.9, label=f"$u_{j + 1}$")
        if not same_limit:
            ax_u.axhline(u_max[j], color=colour, ls="--", lw=0.9)
            ax_u.axhline(-u_max[j], color=colour, ls="--", lw=0.9)
    if same_limit:
        ax_u.axhline(u_max[0], color="0.35", ls="--", lw=1.0, label=rf"$\pm u_{{max}}$ = {u_max[0]:g} N m")
        ax_u.axhline(-u_max[0], color="0.35", ls="--", lw=1.0)
    samples = int(result.samples[i])
    if str(result.status[i]) == "failed" and 0 < samples <= len(t):
        for ax in (*failure_axes, ax_u):
            ax.axvline(t[samples - 1], color="tab:red", ls=":", lw=1.0,
                       label=f"failure ({result.failure[i]})" if ax is ax_u else None)
    ax_u.set_xlabel("time (s)")
    ax_u.set_ylabel("torque (N m)")
    ax_u.set_xlim(t[0], t[-1])
    finite_u = np.abs(u[np.isfinite(u)])
    top = max(float(u_max.max()), float(finite_u.max()) if finite_u.size else 0.0)
    ax_u.set_ylim(-1.15 * top, 1.35 * top)  # room for the legend above the +u_max line
    ax_u.legend(fontsize=8, loc="upper right", ncol=u.shape[1] + 2)
    ax_u.grid(True, alpha=0.3)


def _check_recorded(result, i: int, what: str) -> None:
    if result.time is None or result.path is None or result.torque is None:
        raise ValueError(f"{what} needs a result simulated with record=True")
    n = len(result)
    if not -n <= i < n:
        raise IndexError(f"design index {i} out of range for {n} designs")


def plot_evaluation(result, problem, x=None, i: int = 0, path=None) -> Figure:
    """The evaluation figure of design ``i``: :func:`plot_five_bar` for a problem with
    ``task_kinematics`` (five-bar; needs the design vector ``x``), else :func:`plot_tracking`."""
    if x is not None and callable(getattr(problem, "task_kinematics", None)):
        return plot_five_bar(result, problem, np.asarray(x, dtype=float), i=i, path=path)
    return plot_tracking(result, problem, i=i, path=path)


def plot_five_bar(result, problem, x, i: int = 0, path=None) -> Figure:
    """Five-bar evaluation figure of design ``x`` (51,), design ``i`` of a recorded ``result``.

    Panels: (a) the end-effector path (forward kinematics of the recorded q) against the
    desired path, (b) the torques against ``+-u_max``, (c) the manipulability along the task,
    (d) the unactuated angles ``q3, q4``. Returns the figure; writes it to ``path`` if given.
    """
    _check_recorded(result, i, "plot_five_bar")
    t = np.asarray(result.time, dtype=float)
    kin = problem.task_kinematics(x, result.path[i])
    desired = problem.task_points(t)
    u = np.asarray(result.torque[i], dtype=float)
    u_max = np.broadcast_to(np.asarray(problem.settings.input_limit, dtype=float), (u.shape[1],))
    fig = Figure(figsize=(10.0, 7.5))
    grid = fig.add_gridspec(2, 2)
    ax_path, ax_u = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])
    ax_m, ax_q = fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[1, 1])

    ax_path.plot(desired[:, 0], desired[:, 1], color="black", lw=1.2, ls="--", label="desired path")
    p = kin["end_effector"]
    ax_path.plot(p[:, 0], p[:, 1], color="tab:red", lw=1.0, label="end effector")
    finite = np.flatnonzero(np.all(np.isfinite(p), axis=1))
    if finite.size:
        ax_path.plot(*p[finite[0]], "o", color="tab:red", ms=4, label="start")
    ax_path.set_xlabel("x (m)")
    ax_path.set_ylabel("y (m)")
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_title("(a) end-effector path", fontsize=10)
    ax_path.legend(fontsize=8, loc="best")
    ax_path.grid(True, alpha=0.3)

    _torque_panel(ax_u, t, u, u_max, result, i, failure_axes=(ax_m, ax_q))
    ax_u.set_title("(b) joint torques", fontsize=10)

    ax_m.plot(t, kin["manipulability"], color="tab:green", lw=1.0)
    ax_m.axhline(0.5, color="0.35", ls="--", lw=0.9, label="isotropic (1/2)")
    ax_m.set_xlabel("time (s)")
    ax_m.set_ylabel(r"$\sqrt{\det A}\,/\,\mathrm{tr}\,A$")
    ax_m.set_xlim(t[0], t[-1])
    ax_m.set_title("(c) manipulability along the task", fontsize=10)
    ax_m.legend(fontsize=8, loc="lower right")
    ax_m.grid(True, alpha=0.3)

    for k, name in enumerate(("$q_3$", "$q_4$")):
        ax_q.plot(t, kin["passive"][:, k], color=_JOINT_COLOURS[k + 2], lw=1.0, label=name)
    ax_q.set_xlabel("time (s)")
    ax_q.set_ylabel("angle (rad)")
    ax_q.set_xlim(t[0], t[-1])
    ax_q.set_title("(d) unactuated angles", fontsize=10)
    ax_q.legend(fontsize=8, loc="best")
    ax_q.grid(True, alpha=0.3)

    fig.suptitle(_title(problem, result, i), fontsize=11)
    fig.tight_layout()
    _save(fig, path)
    return fig


def plot_link_shapes(shapes: Sequence[LinkShape], path=None, i: int = 0, labels: Sequence[str] | None = None) -> Figure:
    """Outlines of links (:func:`mechatron.geometry.outline`), stacked top to bottom.

    ``shapes``: one :class:`LinkShape` per link; batched fields (shape ``(N,)``) are
    drawn for design ``i``. Holes C (origin) and B (``(a, 0)``) are marked. Returns the
    figure; writes it to ``path`` if given.
    """
    shapes = list(shapes)
    if not shapes:
        raise ValueError("plot_link_shapes needs at least one LinkShape")
    labels = list(labels) if labels is not None else [f"link {k + 1}" for k in range(len(shapes))]
    fig = Figure(figsize=(8.0, 1.2 + 1.1 * len(shapes)))
    ax = fig.add_subplot(1, 1, 1)
    ticks = []
    for k, (closed, holes) in enumerate(stacked_outlines(shapes, i)):
        colour = _JOINT_COLOURS[k % len(_JOINT_COLOURS)]
        ax.fill(closed[:, 0], closed[:, 1], color=colour, alpha=0.25, lw=0)
        ax.plot(closed[:, 0], closed[:, 1], color=colour, lw=1.2)
        ax.plot(holes[:, 0], holes[:, 1], "o", color="black", ms=3.5, mfc="white")
        ticks.append((holes[0, 1], labels[k]))
    ax.set_yticks([s for s, _ in ticks], [name for _, name in ticks])
    ax.set_xlabel("x in the link frame (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_title("link outlines (holes C at x = 0 and B at x = a)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    return fig


def _tidy_log_axis(axis) -> None:
    """Tick labels of a log ``axis`` that never run together: decade labels where the view spans
    two decades or more; below that plain numbers at 1, 2, 5 x 10^k (e.g. 0.02, 0.05, 0.1), or,
    where fewer than two of those fall inside (a view within a decade), at most five evenly
    spaced ones; minor ticks unlabelled."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullFormatter

    low, high = sorted(axis.get_view_interval())
    axis.set_minor_formatter(NullFormatter())
    if not (low > 0 and np.log10(high / low) < 2):
        return
    decades = np.arange(np.floor(np.log10(low)), np.ceil(np.log10(high)) + 1)
    ticks = [m * 10.0 ** d for d in decades for m in (1, 2, 5) if low <= m * 10.0 ** d <= high]
    axis.set_major_locator(FixedLocator(ticks) if len(ticks) >= 2 else MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10]))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))


def plot_front(F, path=None, labels: Sequence[str] = ("J1", "J2"), title: str | None = None, log: bool = True,
               marker_size: float = 14.0) -> Figure:
    """Scatter of a two-objective front ``F`` (n, 2), seed 000 Fig. 3 style (see :func:`plot_fronts`)."""
    return plot_fronts({"archive": F}, path=path, labels=labels, title=title, log=log, marker_size=marker_size)


_FRONT_STYLES = [dict(marker="o", edgecolors="black"), dict(marker="s", edgecolors="tab:blue"),
                 dict(marker="^", edgecolors="tab:green"), dict(marker="D", edgecolors="tab:purple"),
                 dict(marker="v", edgecolors="tab:red"), dict(marker="P", edgecolors="tab:orange")]


def plot_fronts(fronts: dict, path=None, labels: Sequence[str] = ("J1", "J2"), title: str | None = None,
                log: bool = True, marker_size: float = 14.0, marks: dict | None = None) -> Figure:
    """Two-objective fronts ``{name: F (n, 2)}`` on one axes (seed 000 Figs. 3-4).

    Open markers, one style per front, on log-log axes (``log=True``); ``labels`` on the
    axes, each front's point count in the legend. Points with a value <= 0 cannot sit on
    log axes: they are left out and counted in the legend (with no positive point at all
    the axes are linear). Non-finite rows are not drawn. ``marks`` ``{name: (f1, f2)}``
    adds filled markers (e.g. the paper's chosen designs); a mark may also be a dict
    ``{"point": (f1, f2), "marker": "^", "filled": False, "color": ...}``. Returns the
    figure; writes it to ``path`` if given.
    """
    cleaned = {}
    for name, F in fronts.items():
        F = np.asarray(F, dtype=float)
        if F.size == 0:
            F = F.reshape(0, 2)
        if F.ndim != 2 or F.shape[1] != 2:
            raise ValueError(f"plot_front needs an (n, 2) objective array, got shape {F.shape} for {name!r}")
        cleaned[name] = F[np.all(np.isfinite(F), axis=1)]
    if len(labels) != 2:
        raise ValueError(f"labels must name the two objectives, got {labels!r}")
    use_log = bool(log and any(np.all(F > 0, axis=1).any() for F in cleaned.values()))
    fig = Figure(figsize=(5.5, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    drawn = 0
    for k, (name, F) in enumerate(cleaned.items()):
        n_all = len(F)
        if use_log:
            F = F[np.all(F > 0, axis=1)]
        F = F[np.lexsort((F[:, 1], F[:, 0]))]
        label = f"{name} ({n_all} points"
        if len(F) < n_all:
            label += f"; {n_all - len(F)} with a value <= 0 not shown"
        label += ")"
        ax.scatter(F[:, 0], F[:, 1], s=marker_size, facecolors="none", linewidths=0.8, label=label,
                   **_FRONT_STYLES[k % len(_FRONT_STYLES)])
        drawn += len(F)
    for k, (name, mark) in enumerate((marks or {}).items()):
        style = dict(mark) if isinstance(mark, dict) else {"point": mark}
        point = style.pop("point")
        style.setdefault("marker", "*^s"[k % 3])
        if style.pop("filled", True):
            style.setdefault("color", "tab:red")
        else:
            style = {"facecolors": "none", "edgecolors": style.pop("color", "black"), "linewidths": 1.5, **style}
        ax.scatter([point[0]], [point[1]], s=70, zorder=5, label=name, **style)
    if use_log:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.autoscale_view()
        _tidy_log_axis(ax.xaxis)
        _tidy_log_axis(ax.yaxis)
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.grid(True, which="both", alpha=0.25, lw=0.5)
    ax.tick_params(direction="in", which="both", top=True, right=True)
    if drawn or marks:
        ax.legend(fontsize=8, loc="best", frameon=False)
    else:
        ax.text(0.5, 0.5, "empty front", transform=ax.transAxes, ha="center", va="center", color="0.4")
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    return fig


def plot_series(time, panels, path=None, title: str | None = None, hlines: dict | None = None,
                vlines: dict | None = None, xlabel: str = "time (s)", yscales: dict | None = None) -> Figure:
    """Time series on stacked panels: ``panels`` is a list of ``(ylabel, {label: y (T,)})``.

    ``hlines`` ``{panel index: (value, label)}`` draws a reference line (e.g. the desired
    radius of seed 001 Fig. 7), ``vlines`` a dashed vertical one at that abscissa (e.g. Fig.
    6's all-feasible generation); ``yscales`` ``{panel index: "symlog"}`` (or any matplotlib
    scale) sets a panel's y scale. NaN samples are not drawn. Returns the figure; writes it to
    ``path`` if given.
    """
    t = np.asarray(time, dtype=float)
    fig = Figure(figsize=(8.0, 2.2 + 2.3 * len(panels)))
    styles = ("-", "--", ":", "-.")
    for k, (ylabel, series) in enumerate(panels):
        ax = fig.add_subplot(len(panels), 1, k + 1)
        for m, (label, y) in enumerate(series.items()):
            ax.plot(t, np.asarray(y, dtype=float), ls=styles[m % len(styles)], lw=1.0,
                    color=_JOINT_COLOURS[m % len(_JOINT_COLOURS)], label=label)
        if hlines and k in hlines:
            value, label = hlines[k]
            ax.axhline(value, color="black", lw=1.6, label=label)
        if vlines and k in vlines:
            value, label = vlines[k]
            ax.axvline(value, color="black", ls="--", lw=1.0, label=f"{label} ({value:g})")
        if yscales and k in yscales:
            ax.set_yscale(yscales[k])
        ax.set_ylabel(ylabel)
        ax.set_xlim(t[0], t[-1])
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
        if k == len(panels) - 1:
            ax.set_xlabel(xlabel)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    _save(fig, path)
    return fig


def plot_scenario_boxes(groups: dict, path=None, ylabel: str = "J", title: str | None = None, log: bool = True,
                        reference: dict | None = None, separate: bool = False) -> Figure:
    """Box plots of values over scenarios, one box per group ``{name: values (K,)}`` (e.g. a design's
    J1 over K scenarios, or a front's perturbed/nominal ratios). Non-finite values (failed
    scenarios) are left out and counted in the tick label; log axes where every value is > 0.
    ``reference`` ``{name: value}`` draws each group's nominal value as a red line;
    ``separate``: one panel (own scale, labelled by the group's name) per group."""
    names = list(groups)
    if not names:
        raise ValueError("plot_scenario_boxes needs at least one group of values")
    clean = {n: np.asarray(groups[n], dtype=float).ravel() for n in names}
    kept = {n: v[np.isfinite(v)] for n, v in clean.items()}
    panels = [[n] for n in names] if separate else [names]
    fig = Figure(figsize=((3.2 * len(names) + 1) if separate else max(4.0, 1.1 * len(names) + 2), 4.2))
    for p, members in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), p + 1)
        values = [kept[n] for n in members]
        refs = [reference.get(n, np.nan) if reference else np.nan for n in members]
        ax.boxplot([v if len(v) else [np.nan] for v in values], showfliers=True)
        ax.set_xticks(range(1, len(members) + 1),
                      [f"{n}\n({len(kept[n])} of {len(clean[n])})" for n in members], fontsize=8)
        drawn = False
        for k, r in enumerate(refs, start=1):
            if np.isfinite(r):
                ax.plot([k - 0.3, k + 0.3], [r, r], color="tab:red", lw=1.5, label=None if drawn else "nominal")
                drawn = True
        if drawn:
            ax.legend(fontsize=8)
        everything = np.concatenate(values + [np.asarray([r for r in refs if np.isfinite(r)])])
        if log and everything.size and np.all(everything > 0):
            ax.set_yscale("log")
        ax.set_ylabel(members[0] if separate else ylabel)
    fig.suptitle(title or "over the scenarios (completed of all in brackets)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    return fig


def plot_shares(shares: dict, path=None, ylabel: str = "share", title: str | None = None,
                target: float | None = None) -> Figure:
    """Bars of shares in [0, 1] ``{name: share}`` (e.g. divergence over (design, scenario) pairs),
    with an optional ``target`` line."""
    names = list(shares)
    fig = Figure(figsize=(max(4.0, 1.2 * len(names) + 2), 3.6))
    ax = fig.add_subplot(1, 1, 1)
    values = [float(shares[n]) for n in names]
    bars = ax.bar(range(len(names)), values, color=[_JOINT_COLOURS[k % len(_JOINT_COLOURS)] for k in range(len(names))])
    for bar, v in zip(bars, values):
        ax.text(bar.get_x() + bar.get_width() / 2, v, f"{100 * v:.1f} %", ha="center", va="bottom", fontsize=8)
    if target is not None:
        ax.axhline(target, color="black", ls="--", lw=1, label=f"target {100 * target:g} %")
        ax.legend(fontsize=8)
    ax.set_xticks(range(len(names)), names, fontsize=8)
    ax.set_ylim(0, max(1e-3, max(values + [target or 0])) * 1.2)
    ax.set_ylabel(ylabel)
    ax.set_title(title or "", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    return fig


def plot_indicator(curves: dict, path=None, ylabel: str = "hypervolume", title: str | None = None,
                   notes: dict | None = None) -> Figure:
    """An indicator against evaluations: ``{label: [(evaluations (K,), values (K,)), ...]}`` (one
    pair per seed). Each seed is a thin line, the mean over seeds (on the first seed's
    evaluations, each seed's value being its latest snapshot at or before) a thick one.
    ``notes`` ``{label: text}`` go into the legend (e.g. why a hypervolume is 0).
    Returns the figure; writes it to ``path`` if given."""
    fig = Figure(figsize=(6.0, 4.0))
    ax = fig.add_subplot(1, 1, 1)
    for k, (label, runs) in enumerate(curves.items()):
        colour = f"C{k % 10}"
        for evaluations, values in runs:
            ax.plot(evaluations, values, color=colour, lw=0.6, alpha=0.4)
        grid = np.asarray(runs[0][0], dtype=float)
        at = [np.asarray(v, dtype=float)[np.clip(np.searchsorted(e, grid, side="right") - 1, 0, len(e) - 1)]
              for e, v in runs]
        note = (notes or {}).get(label)
        ax.plot(grid, np.mean(at, axis=0), color=colour, lw=1.8,
                label=f"{label} ({len(runs)} seeds" + (f"; {note}" if note else "") + ")")
    ax.set_xlabel("evaluations")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if curves:
        ax.legend(fontsize=8, loc="best", frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    return fig
