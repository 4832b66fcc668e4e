"""``mechatron evaluate`` and ``mechatron bench``: one design, and the evaluator's speed."""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from mechatron.io import (
    EXAMPLE_DESIGNS,
    evaluate_design,
    example_design_path,
    load_design,
    reference_design,
    replicate_design,
    resolve_design_path,
    result_summary,
    write_json_atomic,
)
from mechatron.problems import get_problem, problem_names
from mechatron.cli.common import Integrator, Variant, _FORCE_HELP, _ROBUST_HELP, _check_outputs, _check_plot, _check_problem, _fail, _fmt, _one_of, _print_robust, _robust_problem, app, console, err_console


_FAILURE_WHY = {
    "diverged": "the closed loop went unstable: a state, a torque or a cost grew without bound",
    "dynamics-singular": "the mass matrix became singular",
    "kinematic-singularity": "the arm reached a kinematic singularity (its Jacobian lost rank)",
    "reference-unreachable": "the reference left the arm's reach",
    "invalid-design": "a parameter of the design is not finite",
    "non-physical-geometry": "the link geometry is not physical (e.g. a link of non-positive mass), so it was "
                             "not simulated",
}


def _failure_advice(summary: dict, problem, integrator: str) -> str:
    """Why a design failed and what to try, for ``evaluate``'s output."""
    failure = summary["failure"]
    t = max(summary["samples"] - 1, 0) * problem.settings.dt
    text = f"[red]failed[/red]: {_FAILURE_WHY.get(failure, failure)}"
    if failure != "non-physical-geometry":
        text += f" at t = {t:.3g} s ({summary['samples']} of {summary['n_samples']} samples)"
    if failure == "diverged" and integrator == "euler":
        text += (f". High gains can make the explicit Euler step (dt = {problem.settings.dt:g} s) unstable "
                 "where the closed loop is not: try --integrator rk4 (the bundled sm design completes with it).")
    elif failure == "diverged":
        text += ". With RK4 too, the design's gains do not stabilise this task."
    return text


@app.command()
def evaluate(
    problem_name: str = typer.Argument(..., metavar="PROBLEM", callback=_check_problem,
                                       help=f"Registered problem name ({', '.join(problem_names())})."),
    design: str = typer.Option(..., "--design", "-d", metavar="FILE.json",
                               help=f"Design file (JSON) or bundled design; sm needs --integrator rk4. Bundled: "
                                    f"{', '.join(EXAMPLE_DESIGNS)} (seed 000's Table 6), synergetic, sequential "
                                    "(five-bar, seed 001's Table 3)."),
    variant: Optional[Variant] = typer.Option(None, "--variant", metavar="VARIANT",
                                              help="Bounds variant: corrected or as-printed (default: the design "
                                                   "file's, else corrected)."),
    integrator: Optional[Integrator] = typer.Option(None, "--integrator",
                                                    help="Time integrator (default: the problem's; "
                                                         "serial-parallel-3dof euler, five-bar rk4)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Write the tracking figure (PNG, PDF, SVG)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the result summary as JSON."),
    robust_spec: Optional[str] = typer.Option(None, "--robust", metavar="SPEC",
                                              help=_ROBUST_HELP + " Prints a table over the scenarios; --plot "
                                                                  "then writes a box plot of J over them."),
    robust_statistic: Optional[str] = typer.Option(None, "--robust-statistic",
                                                   help="With --robust: mean (default), worst or cvar:ALPHA over "
                                                        "the scenarios."),
    robust_seed: Optional[int] = typer.Option(None, "--robust-seed",
                                              help="With --robust: seed of the random scenarios (default 0)."),
    old_statistic: Optional[str] = typer.Option(None, "--statistic", hidden=True),  # earlier names, kept working
    old_seed: Optional[int] = typer.Option(None, "--seed", hidden=True),
    force: bool = typer.Option(False, "--force", help=_FORCE_HELP),
) -> None:
    """Simulate one design and report objectives, constraints and peak torques (with --robust: over scenarios)."""
    robust_statistic = _one_of("--robust-statistic", robust_statistic, "--statistic", old_statistic)
    robust_seed = _one_of("--robust-seed", robust_seed, "--seed", old_seed)
    if robust_spec is None and (robust_statistic is not None or robust_seed is not None):
        raise _fail("--robust-statistic and --robust-seed apply with --robust SPEC")
    robust_statistic = "mean" if robust_statistic is None else robust_statistic
    robust_seed = 0 if robust_seed is None else robust_seed
    _check_plot(plot)  # before simulating, so a typo costs nothing
    _check_outputs(plot, json_out, force=force)
    path = resolve_design_path(design)
    named_design = None
    if not path.exists():  # a reference design of the problem, e.g. five-bar's "synergetic"
        named_design = reference_design(get_problem(problem_name), design)
    try:
        design_dict = named_design if named_design is not None else load_design(path)
    except FileNotFoundError:
        raise _fail(f"design file not found: {path} (or give a bundled example: "
                    f"{', '.join(EXAMPLE_DESIGNS)})") from None
    except (OSError, ValueError) as error:
        raise _fail(str(error)) from None
    named = design_dict.get("problem")
    if named is not None and named != problem_name:
        raise _fail(f"{path}: the design is for problem {named!r}, not {problem_name!r}")
    chosen = variant.value if variant is not None else design_dict.get("variant", "corrected")
    if variant is not None and design_dict.get("variant") not in (None, chosen):
        err_console.print(f"[yellow]note:[/yellow] evaluating under variant {chosen!r} "
                          f"(the design file says {design_dict['variant']!r})")
    options = {"integrator": integrator.value} if integrator is not None else {}
    along_task = getattr(get_problem(problem_name), "trajectory_summary", None) is not None
    try:
        problem = get_problem(problem_name, variant=chosen, **options)
        if named_design is not None:
            design_dict = reference_design(problem, design)
        else:
            design_dict = load_design(path, problem=problem)  # recheck the widths against this problem
        recorded = design_dict.get("robust")
        if robust_spec is not None:
            if recorded is not None:
                err_console.print(f"[yellow]note:[/yellow] over --robust {escape(robust_spec)}, not the "
                                  f"{len(recorded.get('scenarios', {}).get('labels') or [])} scenarios of the robust "
                                  "run the design file records")
            return _evaluate_robust(problem, design_dict, path, robust_spec, robust_statistic, robust_seed,
                                    plot, json_out)
        if recorded is not None:
            from mechatron.experiments.runner import robust_problem

            try:
                rp = robust_problem(problem, recorded)
            except ValueError as error:
                raise _fail(f"{path}: 'robust' {error}") from None
            console.print(f"the design comes from a robust run: evaluated over its {rp.n_scenarios} scenarios, as "
                          f"recorded in {escape(path.name)} (`--robust nominal` for the nominal closed loop alone)")
            spec = (recorded.get("scenarios", {}).get("recipe") or {}).get("spec") or "the run's scenarios"
            return _evaluate_robust(problem, design_dict, path, str(spec), "mean", 0, plot, json_out, rp=rp)
        result = evaluate_design(problem, design_dict, record=plot is not None or along_task)
    except ValueError as error:
        raise _fail(str(error)) from None
    summary = result_summary(problem, result)
    if along_task and "x" in design_dict:
        summary["along_task"] = problem.trajectory_summary(np.asarray(design_dict["x"]), result)

    console.print(f"[bold]{problem_name}[/bold] · design {escape(str(path.name))} · "
                  f"variant {chosen} · {problem.settings.integrator}")
    table = Table()
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("limit", justify="right")
    failed = summary["status"] == "failed"
    for name in problem.objective_names:
        table.add_row(name, "— (failed)" if failed else _fmt(summary[name]), "")
    colour = {"feasible": "green", "infeasible": "yellow", "failed": "red"}[summary["status"]]
    table.add_row("status", f"[{colour}]{summary['status']}[/{colour}]", "")
    table.add_row("failure", summary["failure"] or "—", "")
    table.add_row("violations", str(summary["violation_count"]), "0")
    table.add_row("constraint distance", _fmt(summary["constraint_distance"]), "0")
    for j, (peak, limit) in enumerate(zip(summary["max_abs_torque"], summary["torque_limit"])):
        over = peak is not None and peak > limit
        value = _fmt(peak, "N m")
        table.add_row(f"peak |u{j + 1}|", f"[red]{value}[/red]" if over else value, _fmt(limit, "N m"))
    table.add_row("samples", f"{summary['samples']} / {summary['n_samples']}", "")
    for name, value in summary.get("along_task", {}).items():
        if name in problem.objective_names:
            continue
        if isinstance(value, list):
            value = f"[{value[0]:.4g}, {value[1]:.4g}]"
        table.add_row(name, "—" if value is None else (value if isinstance(value, str) else _fmt(value)), "")
    console.print(table)
    if failed:
        console.print(_failure_advice(summary, problem, problem.settings.integrator), soft_wrap=True)

    if plot is not None:
        from mechatron.plotting import plot_evaluation

        try:
            plot_evaluation(result, problem, x=design_dict.get("x"), path=plot)
        except (OSError, ValueError) as error:
            raise _fail(f"cannot write the figure {plot}: {error}", code=1) from None
        console.print(f"figure written to {escape(str(plot))}")
    if json_out is not None:
        try:
            write_json_atomic(json_out, {**summary, "design_file": str(path)})
        except OSError as error:
            raise _fail(f"cannot write {json_out}: {error}", code=1) from None
        console.print(f"summary written to {escape(str(json_out))}")


def _evaluate_robust(problem, design_dict, path, spec, statistic, seed, plot, json_out, rp=None) -> None:
    """``evaluate --robust``: the design over the scenarios, a table, a box plot of J, a JSON summary
    (``rp``: the robust problem already built, e.g. from the design file's scenarios)."""
    rp = _robust_problem(problem, spec, statistic, seed, 0.0) if rp is None else rp
    result = evaluate_design(rp, design_dict)
    console.print(f"[bold]{escape(str(problem.describe().get('problem', '')))}[/bold] · design "
                  f"{escape(str(path.name))} · robust {escape(spec)} · {problem.settings.integrator}")
    _print_robust(rp, result)
    nominal = evaluate_design(problem, design_dict)
    per = result.per_scenario
    if plot is not None:
        from mechatron.plotting import plot_scenario_boxes

        groups = {name: np.where(per.status[0] == "failed", np.nan, per.objectives[0, :, j])
                  for j, name in enumerate(problem.objective_names)}
        reference = {name: (nominal.objectives[0, j] if nominal.status[0] != "failed" else np.nan)
                     for j, name in enumerate(problem.objective_names)}
        try:
            plot_scenario_boxes(groups, path=plot, ylabel="objective value", reference=reference, separate=True,
                                title=f"{path.name}: objectives over {rp.n_scenarios} scenarios ({spec})")
        except (OSError, ValueError) as error:
            raise _fail(f"cannot write the figure {plot}: {error}", code=1) from None
        console.print(f"box plot written to {escape(str(plot))}")
    if json_out is not None:
        summary = result_summary(rp, result)
        summary["failure_share"] = float(result.failure_share[0])
        summary["scenarios"] = [dict(label=row["label"], status=row["status"], failure=row["failure"],
                                     **dict(zip(problem.objective_names, row["objectives"])))
                                for row in rp.scenario_rows(result)]
        try:
            write_json_atomic(json_out, {**summary, "design_file": str(path)})
        except OSError as error:
            raise _fail(f"cannot write {json_out}: {error}", code=1) from None
        console.print(f"summary written to {escape(str(json_out))}")


@app.command()
def bench(
    population: int = typer.Option(2000, "--population", "-n", min=1, help="Designs per evaluation call."),
    repeats: int = typer.Option(3, "--repeats", "-r", min=1, help="Timed evaluation calls."),
    integrator: Integrator = typer.Option(Integrator.euler, "--integrator", help="Time integrator."),
) -> None:
    """Time batched evaluation of full-length designs (the TM design, gains jittered by 0.1%)."""
    import numba

    problem = get_problem("serial-parallel-3dof", integrator=integrator.value)
    design = load_design(example_design_path("tm"), problem=problem)
    batch = replicate_design(design, population, gain_jitter=1e-3, seed=0)
    console.print(f"[bold]bench[/bold] · serial-parallel-3dof · TM design × {population} "
                  f"(gains ±0.1%) · {integrator.value}")
    with console.status("compiling and warming up…"):
        start = time.perf_counter()
        evaluate_design(problem, replicate_design(design, 2, gain_jitter=1e-3, seed=1))
        warmup = time.perf_counter() - start
    console.print(f"warm-up (compilation): {warmup:.2f} s")

    times = []
    with Progress(TextColumn("timing"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=console) as progress:
        task = progress.add_task("repeats", total=repeats)
        for _ in range(repeats):
            start = time.perf_counter()
            result = evaluate_design(problem, batch)
            times.append(time.perf_counter() - start)
            progress.advance(task)
    n_samples = problem.settings.n_steps + 1
    complete = float((result.samples == n_samples).mean())

    table = Table()
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("evaluations per second (best)", f"{population / min(times):,.0f}")
    table.add_row("evaluations per second (median)", f"{population / statistics.median(times):,.0f}")
    table.add_row("seconds per call (best)", f"{min(times):.4f}")
    table.add_row("repeats", str(repeats))
    table.add_row("samples per design", str(n_samples))
    table.add_row("numba threads", str(numba.get_num_threads()))
    table.add_row("completed all samples", f"{complete:.1%}")
    console.print(table)
