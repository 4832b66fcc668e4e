"""``mechatron compare``: the algorithms side by side (:mod:`mechatron.experiments.compare`)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.markup import escape
from rich.table import Table

from mechatron.problems import problem_names
from mechatron.cli.common import Integrator, Variant, _LOCAL_CLUSTER_HELP, _SCHEDULER_HELP, _cluster, _fail, app, console, err_console
from mechatron.cli.runs import _stop_code, _stop_signals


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
