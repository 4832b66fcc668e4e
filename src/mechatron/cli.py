"""The ``mechatron`` command line (a thin layer over the library).

::

    mechatron evaluate serial-parallel-3dof --design tm [--variant corrected] [--integrator rk4]
                                            [--plot out.png] [--json out.json]
    mechatron evaluate five-bar --design synergetic|sequential|FILE.json [--plot out.png] [--json out.json]
    mechatron bench [--population 2000] [--repeats 3] [--integrator euler]
    mechatron optimize --problem serial-parallel-3dof --algorithm moeed --eef 0.54 --evaluations 960000
                       --seed 1 --out runs/NAME [--pop-size 100] [--second-pop-size 200] [--variant corrected]
                       [--integrator euler] [--checkpoint-seconds 60]
    mechatron optimize --problem PROBLEM --algorithm hybrid --switch-generation 1600 --population 100
                       [--sqp-max-iter 50] --seed 4 --out runs/NAME      (or --evaluations N for the DE phase)
    mechatron optimize --problem PROBLEM --algorithm de --evaluations 160100 --seed 4 --out runs/NAME
    mechatron resume runs/NAME [--plot front.png] [--restart]
    mechatron demo [--out runs/demo] [--evaluations 960000]
    mechatron explore RUN_DIR [RUN_DIR ...] [--port 8050] [--host 127.0.0.1]   (or --demo)
    mechatron --version

Usage errors (unknown problem, invalid design file, bad run options, a run directory
already used or in use) exit with code 2; a run file that cannot be written (a full disk)
exits with 1, naming the file; an interrupted run (Ctrl-C, SIGTERM or SIGHUP: it stops after
the current generation, checkpointed; twice: at once) exits with 128 + the signal's number
(130 for Ctrl-C, 143 for SIGTERM, 129 for SIGHUP).
"""

from __future__ import annotations

import contextlib
import statistics
import time
from enum import Enum
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from mechatron import __version__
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

def _reflow(text: str | None) -> str | None:
    """``text`` with each paragraph on one line, so that help is wrapped to the terminal, never mid-sentence."""
    if not text:
        return text
    import inspect

    return "\n\n".join(" ".join(p.split()) for p in inspect.cleandoc(text).split("\n\n"))


class _Group(typer.core.TyperGroup):
    """The command group, reflowing each command's docstring (typer keeps its line breaks)."""

    def get_command(self, ctx, name):
        command = super().get_command(ctx, name)
        if command is not None and not getattr(command, "_reflowed", False):
            command.help = _reflow(command.help)
            command.short_help = command.short_help or (command.help or "").split("\n\n")[0]
            command._reflowed = True
        return command


app = typer.Typer(
    cls=_Group,
    name="mechatron",
    help="Structure-control co-design of mechatronic systems.",
    no_args_is_help=True,
    add_completion=False,
)
console = Console(soft_wrap=True)  # a line is never broken at the terminal width (paths stay whole)
err_console = Console(stderr=True, soft_wrap=True)


class Variant(str, Enum):
    corrected = "corrected"
    as_printed = "as-printed"


class Integrator(str, Enum):
    euler = "euler"
    rk4 = "rk4"


def _fail(message: str, code: int = 2) -> typer.Exit:
    """Print ``message`` as an error and return the Exit to raise."""
    err_console.print(f"[bold red]Error:[/bold red] {escape(message)}", soft_wrap=True)
    return typer.Exit(code)


def _check_problem(name: str) -> str:
    if name not in problem_names():
        raise typer.BadParameter(f"unknown problem {name!r}; valid names: {', '.join(problem_names())}")
    return name


def _version(value: bool) -> None:
    if value:
        console.print(f"mechatron {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="Show the version and exit."),
) -> None:
    """Structure-control co-design of mechatronic systems."""


def _check_plot(plot: Path | None) -> None:
    """Exit 2 before any work if the figure ``plot`` cannot be written (format, directory)."""
    if plot is not None:
        from mechatron.plotting import check_figure_path

        try:
            check_figure_path(plot)
        except ValueError as error:
            raise _fail(str(error)) from None


_SCHEDULER_HELP = "Dask scheduler address (tcp://HOST:8786) or scheduler file (*.json); see docs/cluster.md."
_LOCAL_CLUSTER_HELP = "Start a local Dask cluster of N worker processes for this command (testing)."


def _cluster(scheduler: Optional[str], local_cluster: Optional[int]):
    """The ``with`` context of ``--scheduler``/``--local-cluster`` (a client, or None); usage errors exit 2."""
    import contextlib

    from mechatron.executors import dask_client

    @contextlib.contextmanager
    def opened():
        try:
            manager = dask_client(scheduler, local_cluster)
            client = manager.__enter__()
        except ValueError as error:
            raise _fail(str(error)) from None
        try:
            if client is not None:
                console.print(f"dask cluster: {escape(str(client.scheduler.address))}, "
                              f"{len(client.nthreads())} worker(s)")
            yield client
        except BaseException as error:
            if not manager.__exit__(type(error), error, error.__traceback__):
                raise
        else:
            manager.__exit__(None, None, None)

    return opened()


def _check_new_run(out: Path) -> None:
    """Exit 2 before the banner if ``out`` cannot take a new run (holds one, in use, a file)."""
    from mechatron.experiments import RunError, check_new_run_dir

    try:
        check_new_run_dir(out)
    except RunError as error:
        raise _fail(str(error)) from None


def _fmt(value: float | None, unit: str = "") -> str:
    if value is None:
        return "—"
    text = f"{value:.6g}"
    return f"{text} {unit}" if unit else text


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


def _check_outputs(*targets: Optional[Path], force: bool = False) -> None:
    """Usage error (exit 2), before any work, for user-named output files (None: no output) that may not
    be written: a missing folder, a directory, a run's own file (never), an existing file without
    ``--force`` (:func:`mechatron.experiments.check_output_file`), or two outputs naming one file."""
    from mechatron.experiments import RunError, check_output_file

    seen = {}
    for target in targets:
        if target is None:
            continue
        try:
            check_output_file(target, force=force)
        except RunError as error:
            raise _fail(str(error)) from None
        resolved = target.resolve()
        if resolved in seen:
            raise _fail(f"{seen[resolved]} and {target} name the same file; give two file names")
        seen[resolved] = target


_FORCE_HELP = "Overwrite output files that exist (a run's own files are never overwritten)."


_ROBUST_HELP = ("Judge over scenarios, e.g. initial-state:20:0.1 (20 starts within 10 %), parameters:4:0.1 "
                "(plants), nominal, joined by * or +; see docs/robust.md.")


def _robust_problem(problem, spec: str | None, statistic: str, seed: int, max_failure_share: float):
    """``problem`` over the scenarios of ``spec`` (None: ``problem`` itself); usage error on bad input."""
    if spec is None:
        if statistic != "mean" or max_failure_share != 0.0:
            raise _fail("--robust-statistic and --max-failure-share apply with --robust SPEC")
        return problem
    from mechatron.robust import parse_scenarios, parse_statistic, robust

    try:
        return robust(problem, parse_scenarios(problem, spec, seed), parse_statistic(statistic), max_failure_share)
    except (TypeError, ValueError) as error:
        raise _fail(str(error)) from None


def _print_robust(problem, result) -> None:
    """Per-scenario table of one design over a robust problem's scenarios, then the aggregate."""
    per = result.per_scenario
    table = Table(title=f"{problem.n_scenarios} scenarios · objectives: {problem.statistic} over completed ones")
    table.add_column("scenario")
    for name in problem.objective_names:
        table.add_column(name, justify="right")
    table.add_column("status")
    table.add_column("failure")
    for k, row in enumerate(problem.scenario_rows(result)):
        failed = row["status"] == "failed"
        table.add_row(row["label"], *[("—" if failed else _fmt(v)) for v in per.objectives[0, k]], row["status"],
                      row["failure"] or "—")
    agg_failed = result.status[0] == "failed"
    table.add_row(f"[bold]{problem.statistic}[/bold]", *[("—" if agg_failed else _fmt(v)) for v in result.objectives[0]],
                  f"[bold]{result.status[0]}[/bold]", f"failed in {100 * result.failure_share[0]:.3g} %")
    console.print(table)


def _one_of(name: str, value, alias: str, alias_value):
    """The value of option ``name`` or of its earlier name ``alias`` (usage error if both are given)."""
    if value is not None and alias_value is not None:
        raise _fail(f"give {name} only ({alias} is its earlier name)")
    return value if value is not None else alias_value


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


# -- optimisation runs (mechatron.experiments) -------------------------------------------
DEMO_EVALUATIONS = 960_000
"""Default budget of ``mechatron demo`` (its wall time: README, "How long things take")."""


def _run_progress(total: int | None, description: str):
    """A rich progress bar over evaluations and the callback that drives it.

    One text column, the key figure first (archive size, or the best J of a single-objective
    run), then generation, evaluations, feasible share and ``description``: on a narrow console
    rich cuts that column at its end, so the key figure stays whole (80 columns: the figure,
    generation and evaluations)."""
    from rich.progress import TimeRemainingColumn
    from rich.table import Column

    progress = Progress(
        TextColumn("{task.fields[line]}", table_column=Column(ratio=1, no_wrap=True, overflow="ellipsis")),
        BarColumn(bar_width=10),
        TextColumn("ETA"),
        TimeRemainingColumn(compact=True),
        console=console, expand=True,
    )
    of = f"/{total:,}" if total is not None else ""

    def line(key: str, generation: int, evaluations: int, feasible: str) -> str:
        return f"[bold]{key}[/bold] · gen {generation:,} · {evaluations:,}{of} evals · feasible {feasible} · " \
               f"{escape(description)}"

    task = progress.add_task(description, total=total, line=line("archive 0", 0, 0, "—"))

    def update(row: dict) -> None:
        share = row.get("feasible_fraction")
        if "archive_size" in row:
            key = f"archive {row['archive_size']}"
        else:  # single objective (hybrid, de): the best design
            key = f"{row.get('phase') or ''} J {row['best_J']:.6g}".strip()
            key += "" if row["best_feasible"] else " infeasible"
        progress.update(task, completed=row["evaluations"],
                        line=line(key, row["generation"], row["evaluations"], "—" if share is None else f"{share:.0%}"))

    return progress, update


def _options_text(options: dict) -> str:
    """Algorithm options as ``key=value`` words (``defaults`` if none), not a Python dict."""
    return ", ".join(f"{k}={v}" for k, v in options.items()) or "defaults"


def _best_text(best: dict | None) -> str:
    """A single-objective run's best design in words: its J (``failed`` where it did not
    complete), status and the phase that found it; ``no best design`` for None."""
    if best is None:
        return "no best design"
    failed = best.get("status") == "failed"
    value = "failed" if failed else ", ".join(_fmt(v) for v in best.get("F") or [])
    text = f"best J {value}" + ("" if failed else f" ({best.get('status')}")
    found = best.get("found_by")
    return text + (f", found by {found}" if found else "") + ("" if failed else ")")


def _print_summary(summary) -> None:
    table = Table(title=f"run {escape(str(summary.out_dir))}")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("status", summary.status)
    table.add_row("generations", f"{summary.generations:,}")
    spent = f"{summary.evaluations:,}"
    if summary.budget is not None:
        spent += f" (budget {summary.budget:,})"
    table.add_row("evaluations", spent)
    if summary.best is not None:  # hybrid, de
        table.add_row("best J", "— (failed)" if summary.best["status"] == "failed"
                      else ", ".join(_fmt(v) for v in summary.best["F"]))
        table.add_row("best status", f"{summary.best['status']} (found by {summary.best['found_by']})")
        if summary.best.get("sqp_iterations") is not None:
            table.add_row("SQP iterations", str(summary.best["sqp_iterations"]))
    else:
        table.add_row("archive size", f"{summary.archive_size:,}")
    table.add_row("elapsed", f"{summary.elapsed_seconds:,.1f} s")
    for name, path in summary.paths.items():
        table.add_row(name, escape(str(path)))
    console.print(table)
    _warn(summary)


def _warn(summary) -> None:
    """Print the run's warnings (e.g. an empty archive: no feasible design found)."""
    for warning in summary.warnings:
        err_console.print(f"[yellow]warning:[/yellow] {escape(warning)}", soft_wrap=True)


STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")
"""Signals that stop a run as Ctrl-C does (batch schedulers send SIGTERM, a closed terminal SIGHUP)."""


@contextlib.contextmanager
def _stop_signals(handler=None, graceful: bool = False):
    """For the ``with`` block (in the main thread): :data:`STOP_SIGNALS` call ``handler(signum, frame)``;
    by default they raise KeyboardInterrupt as Ctrl-C does or, ``graceful``, the first asks the runs of
    this process to stop after their generation (:func:`~mechatron.experiments.request_stop`, with a
    final checkpoint) and a second raises. The previous handlers come back after. Yields
    ``{"signal": number}``, set by the default handler to the first signal that came."""
    import signal
    import threading

    from mechatron.experiments import request_stop

    seen = {"signal": None}

    def interrupt(signum, frame):
        first = seen["signal"] is None
        seen["signal"] = seen["signal"] or signum
        if graceful and first:
            request_stop()
            return
        raise KeyboardInterrupt

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for name in STOP_SIGNALS:
            number = getattr(signal, name, None)
            if number is not None:
                previous[number] = signal.signal(number, handler or interrupt)
    request_stop(False)
    try:
        yield seen
    finally:
        request_stop(False)
        for number, old in previous.items():
            signal.signal(number, old)


def _stop_code(signum: int | None) -> int:
    """The exit status of a run stopped by ``signum`` (128 + its number; Ctrl-C: 130)."""
    import signal

    return 128 + int(signum if signum is not None else signal.SIGINT)


def _drive(action, total: int | None, description: str, out: Path, resume_hint: str | None = None,
           graceful: bool = True):
    """Run ``action(progress_callback)`` under a progress bar; usage errors exit 2, a file that cannot be
    written 1, Ctrl-C, SIGTERM or SIGHUP 128 + the signal's number, after a final checkpoint (the first
    signal stops the run after its generation; a second, or any when not ``graceful`` (a run on a
    cluster's worker, which the signal does not reach), raises at once)."""
    from mechatron.experiments import RunError, RunWriteError

    progress, update = _run_progress(total, description)
    stop = {"requested": False, "signal": None}

    def on_signal(signum, frame):  # first Ctrl-C (or SIGTERM, SIGHUP): stop after this generation
        stop["signal"] = stop["signal"] or signum  # (checkpointed); a second: now
        if stop["requested"] or not graceful:
            raise KeyboardInterrupt
        stop["requested"] = True

    def show(row: dict) -> None:  # the bar appears with the first generation, not before an error
        if not progress.live.is_started:
            progress.start()
        update(row)
        if stop["requested"]:
            raise KeyboardInterrupt  # between generations: the runner checkpoints this one

    def hide() -> None:
        if progress.live.is_started:
            progress.stop()

    try:
        with _stop_signals(on_signal):
            return action(show)
    except RunWriteError as error:  # e.g. the disk is full: the message names the file and the way out
        hide()
        raise _fail(str(error), code=1) from None
    except (ValueError, RunError) as error:
        hide()
        raise _fail(str(error)) from None
    except OSError as error:  # e.g. an --out that cannot be created
        hide()
        raise _fail(f"cannot use {out}: {error}") from None
    except KeyboardInterrupt:
        hide()
        hint = resume_hint or f"mechatron resume {out}"
        err_console.print(f"[yellow]interrupted[/yellow]; continue with: {escape(hint)}", soft_wrap=True)
        raise typer.Exit(_stop_code(stop["signal"])) from None
    finally:
        hide()


def _write_front(out: Path, plot: Path) -> None:
    from mechatron.experiments import RunError, load_front, read_run_info
    from mechatron.plotting import plot_front

    try:
        F, names = load_front(out)
        names = read_run_info(out).get("objective_labels") or names  # with meaning and units where known
    except RunError as error:
        raise _fail(f"no front figure: {error}", code=1) from None
    if F.shape[1] != 2:
        err_console.print(f"[yellow]note:[/yellow] no front figure for {F.shape[1]} objectives")
        return
    try:
        plot_front(F, path=plot, labels=names, title=f"{out.name}: {len(F)} archive members")
    except (OSError, ValueError) as error:
        raise _fail(f"cannot write the figure {plot}: {error}", code=1) from None
    console.print(f"front written to {escape(str(plot))}")


@app.command()
def optimize(
    problem_name: str = typer.Option("serial-parallel-3dof", "--problem",
                                     help=f"Problem: {', '.join(problem_names())}, or pymoo:NAME (e.g. pymoo:zdt1)."),
    algorithm: str = typer.Option("moeed", "--algorithm", help="moeed, mode (MOEED with eef = 1), pymoo's nsga2, "
                                                               "gde3, spea2, smsemoa, agemoea, ctaea, nsga3, "
                                                               "moead, or for one objective hybrid (DE then SQP) or de (DE alone)."),
    evaluations: Optional[int] = typer.Option(None, "--evaluations", "-n",
                                              help="Evaluation budget, e.g. 960000 (required; hybrid: of the "
                                                   "DE phase, or give --switch-generation instead)."),
    seed: int = typer.Option(..., "--seed", help="Random seed (non-negative integer)."),
    out: Path = typer.Option(..., "--out", "-o", help="Run directory (must not hold a run yet)."),
    eef: Optional[float] = typer.Option(None, "--eef", help="MOEED: share of generations before the exhaustive "
                                                            "exploitation, in (0, 1) (default: the preset's, "
                                                            "paper 0.54)."),
    preset: Optional[str] = typer.Option(None, "--preset",
                                         help="moeed, mode: paper (seed 000's algorithm, default) or improved "
                                              "(GDE3 selection in phase 1, CR 0.3, eef 0.9; docs/moeed-improved.md)."),
    pop_size: Optional[int] = typer.Option(None, "--pop-size", "--population",
                                           help="Population: MOEED's base population BP, the hybrid's NP "
                                                "(default 100)."),
    second_pop_size: Optional[int] = typer.Option(None, "--second-pop-size",
                                                  help="MOEED: phase-2 trials per generation BP2 (default 200)."),
    variant: Optional[Variant] = typer.Option(None, "--variant", metavar="VARIANT",
                                              help="serial-parallel-3dof bounds variant: corrected (default) or "
                                                   "as-printed."),
    integrator: Optional[Integrator] = typer.Option(None, "--integrator",
                                                    help="serial-parallel-3dof integrator (default euler)."),
    switch_generation: Optional[int] = typer.Option(None, "--switch-generation",
                                                    help="hybrid: DE generations before the SQP (G_max, "
                                                         ">= 1; instead of --evaluations)."),
    sqp_max_iter: Optional[int] = typer.Option(None, "--sqp-max-iter",
                                               help="hybrid: SQP iterations (default 50; 0 = DE alone)."),
    checkpoint_seconds: float = typer.Option(60.0, "--checkpoint-seconds", help="Checkpoint interval (s)."),
    checkpoint_generations: Optional[int] = typer.Option(None, "--checkpoint-generations",
                                                         help="Also checkpoint every this many generations."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Also write the front figure (PNG, PDF, SVG)."),
    robust_spec: Optional[str] = typer.Option(None, "--robust", metavar="SPEC",
                                              help=_ROBUST_HELP + " The budget counts robust evaluations (each K "
                                                                  "simulations); the scenarios go into run.json."),
    robust_statistic: str = typer.Option("mean", "--robust-statistic",
                                         help="With --robust: mean, worst or cvar:ALPHA over the scenarios."),
    robust_seed: int = typer.Option(0, "--robust-seed", help="With --robust: seed of the random scenarios."),
    max_failure_share: float = typer.Option(0.0, "--max-failure-share",
                                            help="With --robust: share of scenarios a design may fail in "
                                                 "(a constraint; default 0)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS", help=_SCHEDULER_HELP),
    local_cluster: Optional[int] = typer.Option(None, "--local-cluster", metavar="N", help=_LOCAL_CLUSTER_HELP),
    force: bool = typer.Option(False, "--force", help="Overwrite the --plot figure if it exists."),
) -> None:
    """Run MOEED, MODE, hybrid or DE in a resumable run directory.

    pymoo's nsga2, gde3, spea2, smsemoa, agemoea, ctaea, nsga3 and moead run the same way. With --scheduler or --local-cluster, a mechatron problem's evaluations of each generation go to the
    cluster's workers (a pymoo test problem's whole run goes to one worker); the results are the same.

    It spends the evaluation budget given (hybrid: the DE phase); the hybrid (DE + SQP) and DE take
    one objective. The directory gets run.json, checkpoint.npz, history.csv, pareto.csv (best.json for hybrid and
    de; and .lock, held while a process runs there). Continue an interrupted run with `mechatron resume`."""
    from mechatron.experiments import RunConfig, start_run

    options = {k: v for k, v in (("eef", eef), ("preset", preset), ("pop_size", pop_size),
                                 ("second_pop_size", second_pop_size), ("sqp_max_iter", sqp_max_iter)) if v is not None}
    if switch_generation is not None:
        if algorithm.lower() != "hybrid":
            raise _fail(f"--switch-generation applies to --algorithm hybrid, not {algorithm!r}; "
                        f"set --evaluations instead")
        if evaluations is not None:
            raise _fail("give --evaluations or --switch-generation, not both (the DE phase runs the fewest "
                        "generations reaching --evaluations)")
        if switch_generation < 1:
            raise _fail(f"--switch-generation must be an integer >= 1 (DE generations before the SQP), "
                        f"got {switch_generation}")
        size = pop_size if pop_size is not None else 100
        evaluations = size * (switch_generation + 1) if size > 0 else 1  # pop_size itself is checked below
    elif evaluations is None:
        raise _fail("--evaluations is required (the evaluation budget)"
                    + ("; or give --switch-generation" if algorithm.lower() == "hybrid" else ""))
    problem_options = {k: v.value for k, v in (("variant", variant), ("integrator", integrator)) if v is not None}
    if problem_options and problem_name.startswith("pymoo:"):
        raise _fail(f"--{' and --'.join(problem_options)} apply to mechatron problems "
                    f"({', '.join(problem_names())}), not to {problem_name}")
    robust_config = None
    if robust_spec is not None or robust_statistic != "mean" or max_failure_share != 0.0:
        if problem_name.startswith("pymoo:"):
            raise _fail(f"--robust applies to mechatron problems ({', '.join(problem_names())}), not to {problem_name}")
        try:
            nominal = get_problem(problem_name, **problem_options)
        except ValueError as error:
            raise _fail(str(error)) from None
        rp = _robust_problem(nominal, robust_spec, robust_statistic, robust_seed, max_failure_share)
        robust_config = {"scenarios": rp.scenarios.to_dict(), "max_failure_share": rp.max_failure_share,
                         "statistic": list(rp.statistic) if isinstance(rp.statistic, tuple) else rp.statistic}
        robust_config["scenarios"]["recipe"] = {"spec": robust_spec, "seed": robust_seed,
                                                **rp.scenarios.recipe}
    try:
        config = RunConfig(problem=problem_name, problem_options=problem_options, algorithm=algorithm,
                           algorithm_options=options, evaluations=evaluations, seed=seed,
                           checkpoint_seconds=checkpoint_seconds, checkpoint_generations=checkpoint_generations,
                           robust=robust_config)
        config.build_problem()
    except ValueError as error:
        raise _fail(str(error)) from None
    _check_plot(plot)
    _check_outputs(plot, force=force)
    _check_new_run(out)
    total = config.evaluations
    budget = f"{evaluations:,} evaluations"
    if config.algorithm == "hybrid":
        engine = config.engine_config()
        total = engine.evaluations()
        budget = (f"DE {engine.switch_generation:,} generations ({total:,} evaluations), then SQP "
                  f"<= {engine.sqp_max_iter} iterations")
    if robust_config is not None:
        k = len(robust_config["scenarios"]["labels"])
        budget += f" x {k} scenarios ({config.evaluations * k:,} simulations)"
    console.print(f"[bold]{config.algorithm}[/bold] on {escape(config.problem)} · {budget} "
                  f"· seed {seed} · {escape(str(out))}")
    with _cluster(scheduler, local_cluster) as client:
        if client is not None and config.problem.startswith("pymoo:"):
            summary = _drive(lambda update: client.submit(start_run, config, out, pure=False).result(), None,
                             config.algorithm, out, graceful=False)
        else:
            summary = _drive(lambda update: start_run(config, out, progress=update, executor=client), total,
                             config.algorithm, out)
    _print_summary(summary)
    if plot is not None:
        _write_front(out, plot)


@app.command()
def resume(
    out: Path = typer.Argument(..., metavar="RUN_DIR", help="Run directory written by optimize or demo."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Also write the front figure (PNG, PDF, SVG)."),
    restart: bool = typer.Option(False, "--restart",
                                 help="Start an incomplete run again from zero (same configuration and seed, "
                                      "same results) when its checkpoint is gone or unusable; removes its "
                                      "checkpoint, history and results first (it names them). A complete run "
                                      "is never restarted."),
    force: bool = typer.Option(False, "--force", help="Overwrite the --plot figure if it exists."),
) -> None:
    """Continue an interrupted run from its last checkpoint (a completed run is left as it is)."""
    from mechatron.experiments import CheckpointError, RunConfig, RunError, read_run_info, restart_overwrites, resume_run

    _check_plot(plot)
    _check_outputs(plot, force=force)  # before resuming, so a typo costs nothing
    total, status = None, None
    try:
        info = read_run_info(out)
        status = info.get("status")
        total = RunConfig.from_dict(info["config"]).evaluations
    except CheckpointError as error:  # a damaged run.json: say so before touching anything
        raise _fail(str(error)) from None
    except RunError:
        pass  # no run.json: resume_run reports what is wrong (or resumes from the checkpoint alone)
    if restart and status != "complete" and out.is_dir():
        removed = restart_overwrites(out)
        err_console.print(f"[yellow]restarting[/yellow] {escape(str(out))} from zero; this removes "
                          f"{escape(', '.join(removed)) if removed else 'nothing (no checkpoint, history or results)'}",
                          soft_wrap=True)
    summary = _drive(lambda update: resume_run(out, progress=update, restart=restart), total, "resume", out)
    if summary.already_complete:
        console.print(escape(summary.message))
    _print_summary(summary)
    if plot is not None:
        _write_front(out, plot)


@app.command()
def export(
    out: Path = typer.Argument(..., metavar="RUN_DIR", help="A completed run directory."),
    row: int = typer.Option(..., "--row", "-k", help="Row of pareto.csv (0 = the first archive member)."),
    design_file: Path = typer.Option(..., "--out", "-o", help="Design file to write (JSON); never a run's own file."),
    force: bool = typer.Option(False, "--force", help="Overwrite the design file if it exists."),
) -> None:
    """Write one pareto.csv row of a run as a design file, for `mechatron evaluate --design`."""
    from mechatron.experiments import RunError, design_from_pareto
    from mechatron.io import save_design

    _check_outputs(design_file, force=force)
    try:
        design = design_from_pareto(out, row)
        save_design(design_file, **design)
    except (RunError, ValueError) as error:
        raise _fail(str(error)) from None
    except OSError as error:
        raise _fail(f"cannot write {design_file}: {error}") from None
    console.print(f"design written to {escape(str(design_file))} ({escape(design['note'])})")


@app.command()
def demo(
    out: Path = typer.Option(Path("runs/demo"), "--out", "-o", help="Run directory (must not hold a run yet)."),
    evaluations: int = typer.Option(DEMO_EVALUATIONS, "--evaluations", "-n", help="Evaluation budget."),
) -> None:
    """A few-minute MOEED run on serial-parallel-3dof, writing the run files and front.png.

    MOEED with eef 0.54, seed 1, BP 100, BP2 200; the default budget is 960,000 evaluations (6,575 generations).
    How long it takes, and the first use's compile: README, "How long things take". An --out that already holds
    a run is an error (nothing is touched): choose another --out, or finish an interrupted demo with
    `mechatron resume DIR --plot DIR/front.png`."""
    from mechatron.experiments import RunConfig, start_run

    try:
        config = RunConfig(problem="serial-parallel-3dof", algorithm="moeed", algorithm_options={"eef": 0.54},
                           evaluations=evaluations, seed=1)
    except ValueError as error:
        raise _fail(str(error)) from None
    _check_new_run(out)
    console.print(f"[bold]demo[/bold] · MOEED on serial-parallel-3dof · {evaluations:,} evaluations · seed 1 "
                  f"· {escape(str(out))}")
    summary = _drive(lambda update: start_run(config, out, progress=update), config.evaluations, "moeed", out)
    _print_summary(summary)
    _write_front(out, out / "front.png")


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
        for label, config, run_dir in plan:  # a generator: DE budgets come from the runs before them
            console.print(f"[bold]table2/{label}[/bold] · {config.algorithm} ({_options_text(config.algorithm_options)}) · "
                          f"{config.evaluations:,} evaluations")
            if client is not None:  # one task at a time: the next budget depends on this run
                summary = _drive(lambda update: client.submit(paper1.run_one, config, run_dir, pure=False).result(),
                                 None, label, run_dir, resume_hint=hint, graceful=False)
            else:
                summary = _drive(lambda update: paper1.run_one(config, run_dir, progress=update), config.evaluations,
                                 label, run_dir, resume_hint=hint)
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


# -- the explorer (mechatron.explore) -----------------------------------------------------------
DEMO_DIR = Path("runs/demo")


@app.command()
def explore(
    runs: Optional[list[Path]] = typer.Argument(None, metavar="RUN_DIR...", help="Run directories (one colour each)."),
    port: int = typer.Option(8050, "--port", help="TCP port of the web page."),
    host: str = typer.Option("127.0.0.1", "--host", help="Address to bind (default: this machine only)."),
    demo_run: bool = typer.Option(False, "--demo", help=f"Open on the demo run ({DEMO_DIR}); start it first, "
                                                        "followed live, if it is not there yet."),
    demo_out: Path = typer.Option(DEMO_DIR, "--demo-out", help="Run directory of --demo."),
    refresh: float = typer.Option(2.0, "--refresh", help="Seconds between checks for new checkpoints."),
    allow_host: Optional[list[str]] = typer.Option(None, "--allow-host", metavar="NAME[:PORT]",
                                                   help="Another name the page may be opened under (a proxy's "
                                                        "name; localhost:9000 for an SSH tunnel from port 9000); "
                                                        "the Host header must name the bound address otherwise "
                                                        "(DNS rebinding). Repeatable."),
) -> None:
    """Serve the interactive Pareto explorer: fronts, histories, design cards, exports (Dash, local).

    Open the address it prints in a browser. A run still being written is followed live. Designs
    export as JSON files for `mechatron evaluate --design`; cards as PNG."""
    import signal
    import threading

    # `mechatron explore ... &` starts with SIGINT ignored (the shell's rule for background jobs), and
    # Dash, when imported, chains its own handler to that; restore Python's first, so kill -INT stops it
    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        from mechatron.explore import create_app
    except ImportError as error:
        raise _fail(f"the explorer needs dash and plotly ({error}); pip install 'dash>=2.17' plotly") from None
    runs = list(runs or [])
    if not (1 <= port <= 65535):
        raise _fail(f"--port must be in 1..65535, got {port}")
    if not (refresh > 0):
        raise _fail(f"--refresh must be a positive number of seconds, got {refresh}")
    started = None
    if demo_run:
        runs.insert(0, demo_out)
        if not (demo_out / "run.json").exists():
            _start_demo_in_background(demo_out)
            started = demo_out
    if not runs:
        raise _fail("give at least one RUN_DIR (written by `mechatron optimize` or `mechatron demo`), or --demo")
    for run in runs:
        if not run.is_dir():
            raise _fail(f"no run directory {run}" + (" (it is a file)" if run.exists() else "")
                        + "; give directories written by `mechatron optimize` or `mechatron demo`")
    from mechatron.explore.guard import allowed_hosts

    try:
        allowed_hosts(host, allow_host or [])
    except ValueError as error:
        raise _fail(str(error)) from None
    application = create_app(runs, refresh_ms=int(refresh * 1000), host=host, port=port,
                             allow_hosts=list(allow_host or []))
    from mechatron.explore.runs import NO_FRONT_YET

    for view in application.explorer.runs:
        if view.path == started and view.message.startswith(NO_FRONT_YET):
            continue  # the demo run just started: the page follows it
        if view.message:
            err_console.print(f"[yellow]warning:[/yellow] {escape(view.label)}: {escape(view.message)}", soft_wrap=True)
    console.print(f"mechatron explore · {len(runs)} run(s) · http://{host}:{port}/  (Ctrl-C stops)")
    import logging

    logging.getLogger("werkzeug").setLevel(logging.WARNING)  # no line per request
    try:
        application.run(host=host, port=port, debug=False)
    except OSError as error:
        raise _fail(f"cannot serve on {host}:{port}: {error}; choose another --port") from None


def _start_demo_in_background(out: Path) -> None:
    """Start `mechatron demo`'s run in ``out`` on a thread, checkpointing often so the page follows it."""
    import threading

    from mechatron.experiments import RunConfig, start_run

    _check_new_run(out)
    config = RunConfig(problem="serial-parallel-3dof", algorithm="moeed", algorithm_options={"eef": 0.54},
                       evaluations=DEMO_EVALUATIONS, seed=1, checkpoint_generations=25)

    def work():
        try:
            start_run(config, out)
        except Exception as error:  # shown in the page through run.json's status and error
            err_console.print(f"[bold red]demo run stopped:[/bold red] {escape(str(error))}")

    out.mkdir(parents=True, exist_ok=True)
    thread = threading.Thread(target=work, daemon=True, name="mechatron-demo-run")
    thread.start()
    deadline = time.monotonic() + 60.0  # its run.json comes first (before any compiling): wait for it
    while thread.is_alive() and not (out / "run.json").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    console.print(f"demo run started in {escape(str(out))} ({DEMO_EVALUATIONS:,} evaluations; how long: README, "
                  f"\"How long things take\"); if stopped early, finish it with "
                  f"`mechatron resume {escape(str(out))}`")


@app.command()
def compare(
    problem_name: str = typer.Option("serial-parallel-3dof", "--problem",
                                     help=f"Problem: {', '.join(problem_names())}, or pymoo:NAME (e.g. pymoo:zdt1)."),
    algorithms: str = typer.Option("moeed,mode,nsga2,gde3", "--algorithms",
                                   help="Comma-separated algorithms, each with options as name:key=value:... "
                                        "(e.g. moeed:eef=0.5 or nsga2:pop_size=50)."),
    seeds: int = typer.Option(3, "--seeds", help="Runs per algorithm (seeds 1..N)."),
    evaluations: int = typer.Option(..., "--evaluations", "-n", help="Evaluation budget of every run."),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder (a run directory per algorithm and seed, tables, "
                                                      "figures); rerun to resume."),
    variant: Optional[Variant] = typer.Option(None, "--variant", metavar="VARIANT",
                                              help="serial-parallel-3dof bounds variant: corrected (default) or "
                                                   "as-printed."),
    integrator: Optional[Integrator] = typer.Option(None, "--integrator",
                                                    help="serial-parallel-3dof integrator (default euler)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS", help=_SCHEDULER_HELP),
    local_cluster: Optional[int] = typer.Option(None, "--local-cluster", metavar="N", help=_LOCAL_CLUSTER_HELP),
) -> None:
    """Compare algorithms on one problem: the same budget and seeds for all.

    Each (algorithm, seed) is a resumable run directory OUT/ALGORITHM/seed-S (open it with explore or
    resume). Writes OUT/compare.md (medians over seeds with their range) and compare.csv (hypervolume on a
    common normalisation, IGD where the problem has a reference front, evaluations to the first feasible design, front size, wall time),
    compare.json, fronts.png and hypervolume.png. With --scheduler or --local-cluster each run is a task on
    the cluster's workers (OUT on a file system they share); the table is the same."""
    from mechatron.experiments import RunError, RunWriteError
    from mechatron.experiments.compare import compare as run_compare, median_and_range, parse_algorithms, run_configs

    problem_options = {k: v.value for k, v in (("variant", variant), ("integrator", integrator)) if v is not None}
    if problem_options and problem_name.startswith("pymoo:"):
        raise _fail(f"--{' and --'.join(problem_options)} apply to mechatron problems "
                    f"({', '.join(problem_names())}), not to {problem_name}")
    try:
        specs = parse_algorithms(algorithms)
        configs = run_configs(problem_name, specs, seeds, evaluations, problem_options)
        next(iter(configs.values())).build_problem()
    except ValueError as error:
        raise _fail(str(error)) from None
    console.print(f"[bold]compare[/bold] on {escape(problem_name)} · {', '.join(s.label for s in specs)} · "
                  f"{seeds} seed(s) · {evaluations:,} evaluations each · {escape(str(out))}")

    def report(label, seed, summary):
        console.print(f"  {escape(label)} seed {seed}: {summary.status}, front {summary.archive_size}, "
                      f"{summary.evaluations:,} evaluations, {summary.elapsed_seconds:,.1f} s")

    seen = {"signal": None}
    try:
        with _cluster(scheduler, local_cluster) as client, _stop_signals(graceful=client is None) as seen:
            # the first Ctrl-C, SIGTERM or SIGHUP: stop after the generation, checkpointed
            result = run_compare(problem_name, specs, seeds, evaluations, out, problem_options=problem_options,
                                 client=client, progress=report)
    except RunWriteError as error:  # e.g. the disk is full: the message names the file and the way out
        raise _fail(str(error), code=1) from None
    except (ValueError, RunError) as error:
        raise _fail(str(error)) from None
    except OSError as error:
        raise _fail(f"cannot use {out}: {error}") from None
    except KeyboardInterrupt:
        err_console.print(f"[yellow]interrupted[/yellow]; continue with the same command")
        raise typer.Exit(_stop_code(seen["signal"])) from None
    table = Table("algorithm", "feasible runs", "hypervolume", "IGD", "first feasible", "front size", "wall (s)")
    for row in result.summary:  # median over seeds (lowest–highest)
        def pm(key, digits=4):
            return median_and_range(row, key, digits)
        table.add_row(row["algorithm"], f"{row['runs_with_feasible']}/{row['runs']}", pm("hypervolume"), pm("igd"),
                      pm("first_feasible_evaluations", 6), pm("front_size"), pm("wall_seconds", 3))
    console.print(table)
    console.print(f"tables written to {escape(str(result.paths['markdown']))} and {escape(str(result.paths['csv']))}")


if __name__ == "__main__":  # pragma: no cover
    app()
