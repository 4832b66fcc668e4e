"""The ``mechatron`` command line (a thin layer over the library).

::

    mechatron evaluate serial-parallel-3dof --design tm [--variant corrected] [--integrator rk4]
                                            [--plot out.png] [--json out.json]
    mechatron bench [--population 2000] [--repeats 3] [--integrator euler]
    mechatron --version

Usage errors (unknown problem, invalid design file) exit with code 2.
"""

from __future__ import annotations

import statistics
import time
from enum import Enum
from pathlib import Path
from typing import Optional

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
    replicate_design,
    resolve_design_path,
    result_summary,
    write_json_atomic,
)
from mechatron.problems import get_problem, problem_names

app = typer.Typer(
    name="mechatron",
    help="Structure-control co-design of mechatronic systems.",
    no_args_is_help=True,
    add_completion=False,
)
console = Console()
err_console = Console(stderr=True)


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


def _fmt(value: float | None, unit: str = "") -> str:
    if value is None:
        return "—"
    text = f"{value:.6g}"
    return f"{text} {unit}" if unit else text


@app.command()
def evaluate(
    problem_name: str = typer.Argument(..., metavar="PROBLEM", callback=_check_problem,
                                       help=f"Registered problem name ({', '.join(problem_names())})."),
    design: str = typer.Option(..., "--design", "-d", metavar="FILE.json",
                               help=f"Design file (JSON), or a bundled example: {', '.join(EXAMPLE_DESIGNS)}."),
    variant: Optional[Variant] = typer.Option(None, "--variant",
                                              help="Bounds variant (default: the design file's, else corrected)."),
    integrator: Integrator = typer.Option(Integrator.euler, "--integrator", help="Time integrator."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Write the tracking figure (PNG, PDF, SVG)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the result summary as JSON."),
) -> None:
    """Simulate one design and report objectives, constraints and peak torques."""
    path = resolve_design_path(design)
    try:
        design_dict = load_design(path)
    except FileNotFoundError:
        raise _fail(f"design file not found: {path}") from None
    except (OSError, ValueError) as error:
        raise _fail(str(error)) from None
    named = design_dict.get("problem")
    if named is not None and named != problem_name:
        raise _fail(f"{path}: the design is for problem {named!r}, not {problem_name!r}")
    chosen = variant.value if variant is not None else design_dict.get("variant", "corrected")
    if variant is not None and design_dict.get("variant") not in (None, chosen):
        err_console.print(f"[yellow]note:[/yellow] evaluating under variant {chosen!r} "
                          f"(the design file says {design_dict['variant']!r})")
    try:
        problem = get_problem(problem_name, variant=chosen, integrator=integrator.value)
        design_dict = load_design(path, problem=problem)  # recheck the widths against this problem
        result = evaluate_design(problem, design_dict, record=plot is not None)
    except ValueError as error:
        raise _fail(str(error)) from None
    summary = result_summary(problem, result)

    console.print(f"[bold]{problem_name}[/bold] · design {escape(str(path.name))} · "
                  f"variant {chosen} · {integrator.value}")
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
    console.print(table)

    if plot is not None:
        from mechatron.plotting import plot_tracking

        try:
            plot_tracking(result, problem, path=plot)
        except (OSError, ValueError) as error:
            raise _fail(f"cannot write the figure {plot}: {error}", code=1) from None
        console.print(f"figure written to {escape(str(plot))}")
    if json_out is not None:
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


if __name__ == "__main__":  # pragma: no cover
    app()
