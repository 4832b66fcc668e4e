"""The papers' reproductions: ``mechatron reproduce`` and ``mechatron study``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.markup import escape

from mechatron.problems import get_problem
from mechatron.cli.common import _LOCAL_CLUSTER_HELP, _SCHEDULER_HELP, _cluster, _fail, _fmt, app, console, err_console
from mechatron.cli.runs import _best_text, _drive, _options_text, _stop_code, _stop_signals, _warn


@app.command()
def reproduce(
    paper: str = typer.Argument(..., help="Which paper: paper1 (seed 000, MOEED vs MODE) or paper2 (seed 001, 5R robot)."),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder (runs, tables, figures, summary.md)."),
    scale: float = typer.Option(1.0, "--scale", help=(
        "Share of the paper's budget. paper1: of its generations (1 = 960,000 evaluations per run, as the "
        "paper). paper2: of our sequential design's DE generations (1 = 100 for stage 1, 300 for stage 2; the "
        "paper prints none), and the default of --table2-scale.")),
    runs: int = typer.Option(5, "--runs", help=(
        "paper1: runs (seeds 1..R) per experiment (paper: 5). paper2: seeds of our sequential design, and the "
        "default of --table2-runs.")),
    table2_scale: Optional[float] = typer.Option(None, "--table2-scale", help=(
        "paper2: share of Table 2's G_max (1 = the paper: G_max 100 to 7200 generations of NP 100; ours "
        "max(2, round(G_max x scale))) (default: --scale).")),
    table2_runs: Optional[int] = typer.Option(None, "--table2-runs", help=(
        "paper2: Table 2 seeds (default: --runs); its claims need at least 2.")),
    table2_gmax: str = typer.Option("all", "--table2-gmax",
                                    help="paper2: the paper's G_max values to run, e.g. 100,500,1600; all; none."),
    table2_pop_size: int = typer.Option(100, "--table2-pop-size", help="paper2: NP of the hybrid and DE (paper: 100)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS", help=_SCHEDULER_HELP),
    local_cluster: Optional[int] = typer.Option(None, "--local-cluster", metavar="N", help=_LOCAL_CLUSTER_HELP),
) -> None:
    """Reproduce a paper's results (paper1: seed 000 section 4; paper2: seed 001), claim by claim.

    paper1: experiments 1-5, Tables 2-6, Figs. 3-7 (Figs. 5-7 need a non-empty front in experiment 2).
    paper2: Table 2 and Fig. 6 (the hybrid's G_max sweep, and DE alone at equal simulations and wall
    time, runs under OUT/table2), Tables 3-5, the sequential design, Figs. 7, 9-11, 14. Each summary's claims are
    confirmed, not confirmed, inconclusive (and why) or not reproducible from the printed data (and why).

    Every run is a resumable run directory under OUT/expK/runR: rerunning the command continues an
    interrupted reproduction and skips the finished runs. With --scheduler or --local-cluster each run is
    a task on the cluster's workers (paper1: all at once; paper2: one after another, as each budget
    depends on the runs before), with the same results; OUT must be on a file system the workers share."""
    from mechatron.experiments import paper1

    if paper not in ("paper1", "paper2"):
        raise _fail(f"unknown paper {paper!r}; valid: paper1, paper2")
    with _cluster(scheduler, local_cluster) as client:
        if paper == "paper2":
            return _reproduce_paper2(out, scale, runs, table2_scale, table2_runs, table2_gmax, table2_pop_size,
                                     client=client)
        try:
            plan = list(paper1.planned_runs(out, scale, runs))
        except ValueError as error:
            raise _fail(str(error)) from None
        if client is not None:
            _run_on_cluster(client, plan, f"mechatron reproduce paper1 --scale {scale} --runs {runs} --out {out}")
        else:
            _reproduce_paper1_runs(plan, scale, runs, out)
    _finish_paper1(out, scale, runs)


def _run_on_cluster(client, plan, hint: str) -> None:
    """Every ``(name, config, run_dir)`` of ``plan`` as one task (:func:`paper1.run_one`), reported as each ends."""
    from distributed import as_completed

    from mechatron.experiments import RunError, paper1

    futures = client.map(paper1.run_one, [c for _, c, _ in plan], [d for *_, d in plan], pure=False)
    names = {f.key: (name, c) for f, (name, c, _) in zip(futures, plan)}
    seen = {"signal": None}
    try:
        with _stop_signals() as seen:
            for future in as_completed(futures):
                summary = future.result()
                name, config = names[future.key]
                console.print(f"[bold]{name}[/bold] run {config.seed}: {summary.status}, archive "
                              f"{summary.archive_size}, {summary.elapsed_seconds:,.0f} s")
                _warn(summary)
    except (ValueError, RunError) as error:
        raise _fail(str(error)) from None
    except KeyboardInterrupt:
        err_console.print(f"[yellow]interrupted[/yellow]; continue with: {escape(hint)}", soft_wrap=True)
        raise typer.Exit(_stop_code(seen["signal"])) from None


def _reproduce_paper1_runs(plan, scale: float, runs: int, out: Path) -> None:
    from mechatron.experiments import paper1

    for k, (name, config, run_dir) in enumerate(plan, start=1):
        console.print(f"[bold]{name}[/bold] run {config.seed} ({k}/{len(plan)}) · {config.algorithm} "
                      f"({_options_text(config.algorithm_options)}) · {config.evaluations:,} evaluations")
        summary = _drive(lambda update: paper1.run_one(config, run_dir, progress=update),
                         config.evaluations, f"{name}/run{config.seed}", run_dir,
                         resume_hint=f"mechatron reproduce paper1 --scale {scale} --runs {runs} --out {out}")
        console.print(f"  {summary.status}: archive {summary.archive_size}, {summary.elapsed_seconds:,.0f} s")
        _warn(summary)


def _finish_paper1(out: Path, scale: float, runs: int) -> None:
    import sys

    from mechatron.experiments import paper1
    from mechatron.plotting import plot_fronts, plot_link_shapes, plot_tracking

    console.print("analysing ...")
    results = paper1.analyse(out, scale, runs)
    figures = {}
    fronts = {name: results["filtered"][name] for name, *_ in paper1.EXPERIMENTS}
    labels = get_problem("serial-parallel-3dof").objective_labels
    plot_fronts(fronts, path=out / "fig3_filtered_fronts.png", title="filtered Pareto fronts (Fig. 3)", labels=labels)
    figures["Fig. 3, filtered fronts"] = "fig3_filtered_fronts.png"
    plot_fronts({"exp2": results["filtered"]["exp2"]}, path=out / "fig4_marked.png", marks=paper1.fig4_marks(results),
                title="experiment 2 and the marked designs (Fig. 4)", labels=labels)
    if paper1.same_marked_point(results):
        err_console.print("[yellow]note:[/yellow] both marked designs (TM, SM) are the same point of experiment 2's "
                          "front", soft_wrap=True)
    figures["Fig. 4, marked designs"] = "fig4_marked.png"
    missing = {}
    if not results["marked"]:
        why = "experiment 2's filtered front is empty, so there are no marked designs"
        missing = {"Figs. 5-6 (paths and torques of the marked designs)": why,
                   "Fig. 7 (link shapes of the marked designs)": why}
        err_console.print(f"[yellow]warning:[/yellow] Figs. 5-7 not drawn: {why} (a larger --scale finds some)",
                          soft_wrap=True)
    problem = get_problem("serial-parallel-3dof")
    for label, m in results["marked"].items():
        x = np.asarray(m["x"])[None]
        plot_tracking(problem.simulate(x, record=True), problem, path=out / f"fig5_6_{label}.png")
        plot_link_shapes(problem.link_shapes(x), path=out / f"fig7_{label}_links.png")
        figures[f"Figs. 5-6, {label} path and torques"] = f"fig5_6_{label}.png"
        figures[f"Fig. 7, {label} link shapes"] = f"fig7_{label}_links.png"
    command = "mechatron reproduce " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else \
        f"mechatron reproduce paper1 --scale {scale} --runs {runs} --out {out}"
    summary_path = paper1.write_report(results, out, command, figures, missing)
    console.print(f"summary written to {escape(str(summary_path))}")


@app.command()
def study(
    name: str = typer.Argument(..., metavar="STUDY", help="Which study: robust (nominal vs robust MOEED; docs/robust.md)."),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder (runs, results.json, figures, summary.md)."),
    simulations: int = typer.Option(200_000, "--simulations", help="Closed-loop simulations per run."),
    train: int = typer.Option(10, "--train-scenarios", help="Training initial states of the robust run."),
    heldout: int = typer.Option(20, "--heldout-scenarios", help="Held-out initial states for both fronts."),
    spread: float = typer.Option(0.1, "--spread", help="Relative half-width of the initial-state box."),
    statistic: str = typer.Option("mean", "--robust-statistic", help="mean, worst or cvar:ALPHA."),
    seed: int = typer.Option(1, "--seed", help="Seed of both MOEED runs."),
) -> None:
    """A nominal and a robust MOEED run on serial-parallel-3dof at the same number of simulations, both
    fronts then simulated from held-out initial states (see mechatron.experiments.robust_study).

    Rerunning the command resumes an interrupted study and skips the finished runs."""
    import sys

    from mechatron.experiments import robust_study
    from mechatron.plotting import plot_fronts, plot_scenario_boxes, plot_shares
    from mechatron.robust import parse_statistic

    if name != "robust":
        raise _fail(f"unknown study {name!r}; valid: robust")
    try:
        stat = parse_statistic(statistic)
        robust_study.study_configs(simulations, train, spread, statistic=stat)  # checks before any run
    except ValueError as error:
        raise _fail(str(error)) from None
    out.mkdir(parents=True, exist_ok=True)
    console.print(f"[bold]study robust[/bold] · {simulations:,} simulations per run · {train} training, "
                  f"{heldout} held-out starts · {escape(str(out))}")
    def progress(run, row):
        if row["generation"] % 200 == 0:
            console.print(f"  {run}: generation {row['generation']}, {row['evaluations']:,} evaluations")

    try:
        results = robust_study.run_study(out, progress=progress, simulations=simulations, train=train,
                                         heldout=heldout, spread=spread, statistic=stat, seed=seed)
    except ValueError as error:
        raise _fail(str(error)) from None
    held = results["heldout"]
    labels = get_problem("serial-parallel-3dof").objective_labels
    figures = {}
    fronts = {"nominal run, nominal start": held["nominal"]["nominal_F"],
              "robust run, nominal start": held["robust"]["nominal_F"],
              f"robust run, {statistic} over training starts": results["fronts"]["robust"]}
    plot_fronts({k: np.asarray(v, dtype=float).reshape(-1, 2) for k, v in fronts.items()},
                path=out / "fronts.png", labels=labels, title="final archives of both runs")
    figures["Both fronts (nominal start; the robust run's own objectives too)"] = "fronts.png"
    plot_scenario_boxes({"nominal front": held["nominal"]["J1"], "robust front": held["robust"]["J1"]},
                        path=out / "heldout_J1.png", ylabel="J1 from a held-out start",
                        title="J1 over (design, held-out start) pairs that completed")
    figures["Held-out J1 distributions"] = "heldout_J1.png"
    plot_scenario_boxes({"nominal front": held["nominal"]["J1_ratio"], "robust front": held["robust"]["J1_ratio"]},
                        path=out / "heldout_J1_ratio.png", ylabel="perturbed J1 / nominal J1",
                        title="J1 growth from a held-out start, per completed pair")
    figures["Held-out J1 / nominal J1"] = "heldout_J1_ratio.png"
    plot_shares({f"{k} diverged": held[k]["diverged_share"] or 0.0 for k in ("nominal", "robust")},
                path=out / "heldout_divergence.png", ylabel="share of (design, start) pairs",
                title="divergence from held-out starts", target=robust_study.TARGET_DIVERGENCE)
    figures["Held-out divergence"] = "heldout_divergence.png"
    command = "mechatron study " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else f"mechatron study robust --out {out}"
    path = robust_study.write_summary(results, out, command, figures)
    for k in ("nominal", "robust"):
        h = held[k]
        console.print(f"  {k}: {h['designs']} designs, diverged {100 * (h['diverged_share'] or 0):.3g} % of "
                      f"{h['pairs']} pairs, median J1 ratio {_fmt(h['median_J1_ratio'])}")
    console.print(f"summary written to {escape(str(path))}")


def _reproduce_paper2(out: Path, scale: float, runs: int, table2_scale: float | None = None,
                      table2_runs: int | None = None, table2_gmax: str = "all", table2_pop_size: int = 100,
                      client=None) -> None:
    """``mechatron reproduce paper2``: see :mod:`mechatron.experiments.paper2`."""
    import sys

    from mechatron.experiments import paper1, paper2
    from mechatron.plotting import plot_five_bar, plot_series

    table2_scale = scale if table2_scale is None else table2_scale
    table2_runs = runs if table2_runs is None else table2_runs
    hint = "mechatron reproduce " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else None
    console.print(f"[bold]paper2[/bold] · scale {scale} · {runs} sequential seed(s) · {escape(str(out))}")
    try:
        gmax = paper2.parse_gmax(table2_gmax)
        plan = paper2.planned_table2(out, table2_scale, table2_runs, gmax, table2_pop_size)
        for label, config, run_dir, options in plan:  # a generator: DE budgets come from the runs before them
            console.print(f"[bold]table2/{label}[/bold] · {config.algorithm} ({_options_text(config.algorithm_options)}) · "
                          f"{config.evaluations:,} evaluations")
            if client is not None:  # one task at a time: the next budget depends on this run
                summary = _drive(lambda update: client.submit(paper1.run_one, config, run_dir, pure=False,
                                                              **options).result(),
                                 None, label, run_dir, resume_hint=hint, graceful=False)
            else:
                summary = _drive(lambda update: paper1.run_one(config, run_dir, progress=update, **options),
                                 config.evaluations, label, run_dir, resume_hint=hint)
            console.print(f"  {summary.status}: {_best_text(summary.best)}, {summary.elapsed_seconds:,.0f} s")
    except ValueError as error:
        raise _fail(str(error)) from None
    try:
        with console.status("sequential design and evaluations ..."):
            results = paper2.analyse(out, scale, runs, table2_scale, table2_runs, gmax, table2_pop_size)
    except ValueError as error:
        raise _fail(str(error)) from None
    except OSError as error:
        raise _fail(f"cannot use {out}: {error}") from None
    series, t = results["series"], results["series"]["time"]
    radius = get_problem("five-bar").options["radius"]
    figures = {}
    plot_series(t, [("modulus |p - centre| (m)", series["fig7"])], path=out / "fig7_modulus.png",
                hlines={0: (radius, "desired radius")}, title="trajectory modulus (Fig. 7)")
    figures["Fig. 7, trajectory modulus"] = "fig7_modulus.png"
    errors = series["fig11"]
    plot_series(t, [("x error (m)", {k: v[:, 0] for k, v in errors.items()}),
                    ("y error (m)", {k: v[:, 1] for k, v in errors.items()})], path=out / "fig11_dead_zone_errors.png",
                title="Cartesian position errors: dead zone none / without / with its inverse (Fig. 11)")
    figures["Fig. 11, Cartesian errors with the dead zone"] = "fig11_dead_zone_errors.png"
    for key, name, label in (("fig10", "fig10_compensated.png", "Fig. 10, synergetic design with the compensated "
                              "dead zone"), ("fig14", "fig14_lemniscate.png", "Fig. 14, synergetic design on a lemniscate")):
        problem, x, result = results["recorded"][key]
        plot_five_bar(result, problem, x, path=out / name)
        figures[label] = name
    fig6 = series.get("fig6")
    if fig6 is not None:
        mark = {} if fig6["all_feasible"] is None else {k: (fig6["all_feasible"], "all members feasible") for k in (0, 1)}
        plot_series(fig6["generation"], [("J (symlog)", {"mean J of the simulated members": fig6["mean_J"],
                                                         "best member's J": fig6["best_J"]}),
                                         ("mean violated constraints", {"VC mean": fig6["mean_violations"]})],
                    path=out / "fig6_de_phase.png", vlines=mark, xlabel="generation", yscales={0: "symlog"},
                    title=f"DE phase of the hybrid, G_max {fig6['G']}, seed {fig6['seed']} (Fig. 6)")
        figures["Fig. 6, mean J and mean violated constraints per generation"] = "fig6_de_phase.png"
    command = hint or f"mechatron reproduce paper2 --scale {scale} --runs {runs} --out {out}"
    summary_path = paper2.write_report(results, out, command, figures)
    for claim, verdict, numbers in paper2.claims(results):
        console.print(f"  {escape(verdict)}: {escape(claim)}")
    console.print(f"summary written to {escape(str(summary_path))}")
