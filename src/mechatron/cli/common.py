"""What every command shares: the typer app, the consoles, the enums, errors and option checks."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from mechatron import __version__
from mechatron.problems import problem_names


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
    from mechatron.simulation import set_compile_notice

    set_compile_notice(_compile_notice)


def _compile_notice(message: str) -> None:
    """A kernel compiles (first use): say so on stderr, as the call is silent for a while."""
    err_console.print(message, style="dim", markup=False, highlight=False)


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
