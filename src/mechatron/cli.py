"""The ``mechatron`` command line (a thin layer over the library).

::

    mechatron evaluate serial-parallel-3dof --design tm [--variant corrected] [--integrator rk4]
                                            [--plot out.png] [--json out.json]
    mechatron bench [--population 2000] [--repeats 3] [--integrator euler]
    mechatron optimize --problem serial-parallel-3dof --algorithm moeed --eef 0.54 --evaluations 960000
                       --seed 1 --out runs/NAME [--pop-size 100] [--second-pop-size 200] [--variant corrected]
                       [--integrator euler] [--checkpoint-seconds 60]
    mechatron resume runs/NAME [--plot front.png]
    mechatron demo [--out runs/demo] [--evaluations 960000]
    mechatron --version

Usage errors (unknown problem, invalid design file, bad run options, a run directory
already used or in use) exit with code 2; an interrupted run (Ctrl-C: it stops after the
current generation, checkpointed; twice: at once) exits with 130.
"""

from __future__ import annotations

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


def _refuse_missing_folders(*targets: Optional[Path]) -> None:
    """Usage error (exit 2) for an output file whose folder does not exist (None: no output)."""
    for target in targets:
        if target is not None and not target.parent.is_dir():
            raise _fail(f"cannot write {target}: no directory {target.parent}")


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
    _refuse_missing_folders(plot, json_out)  # before simulating, so a typo costs nothing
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


# -- optimisation runs (mechatron.experiments) -------------------------------------------
DEMO_EVALUATIONS = 960_000
"""Default budget of ``mechatron demo``: measured 3 min 14 s wall time on a 2-core machine (the
evaluator runs ~5,000-6,000 evaluations/s there on MOEED's designs, plus ~10 s of numba compilation)."""


def _run_progress(total: int | None, description: str):
    """A rich progress bar over evaluations and the callback that drives it."""
    from rich.progress import TimeRemainingColumn

    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(bar_width=16),
        TextColumn("gen {task.fields[generation]}"),
        TextColumn("{task.fields[evals]} evals"),
        TextColumn("archive {task.fields[archive]}"),
        TextColumn("feasible {task.fields[feasible]}"),
        TextColumn("ETA"),
        TimeRemainingColumn(compact=True),
        console=console,
    )
    of = f"/{total:,}" if total is not None else ""
    task = progress.add_task(description, total=total, generation=0, archive=0, feasible="—", evals=f"0{of}")

    def update(row: dict) -> None:
        share = row.get("feasible_fraction")
        progress.update(task, completed=row["evaluations"], generation=row["generation"],
                        evals=f"{row['evaluations']:,}{of}", archive=row["archive_size"],
                        feasible="—" if share is None else f"{share:.0%}")

    return progress, update


def _print_summary(summary) -> None:
    table = Table(title=f"run {escape(str(summary.out_dir))}")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("status", summary.status)
    table.add_row("generations", f"{summary.generations:,}")
    table.add_row("evaluations", f"{summary.evaluations:,}")
    table.add_row("archive size", f"{summary.archive_size:,}")
    table.add_row("elapsed", f"{summary.elapsed_seconds:,.1f} s")
    for name, path in summary.paths.items():
        table.add_row(name, escape(str(path)))
    console.print(table)


def _drive(action, total: int | None, description: str, out: Path, resume_hint: str | None = None):
    """Run ``action(progress_callback)`` under a progress bar; usage errors exit 2, Ctrl-C 130."""
    from mechatron.experiments import RunError

    import signal
    import threading

    progress, update = _run_progress(total, description)
    stop = {"requested": False}

    def on_sigint(signum, frame):  # first Ctrl-C: stop after this generation (checkpointed); second: now
        if stop["requested"]:
            raise KeyboardInterrupt
        stop["requested"] = True

    def show(row: dict) -> None:  # the bar appears with the first generation, not before an error
        if not progress.live.is_started:
            progress.start()
        update(row)
        if stop["requested"]:
            raise KeyboardInterrupt  # between generations: the runner checkpoints this one

    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGINT, on_sigint)

    def hide() -> None:
        if progress.live.is_started:
            progress.stop()

    try:
        return action(show)
    except (ValueError, RunError) as error:
        hide()
        raise _fail(str(error)) from None
    except OSError as error:  # e.g. an --out that cannot be created
        hide()
        raise _fail(f"cannot use {out}: {error}") from None
    except KeyboardInterrupt:
        hide()
        hint = resume_hint or f"mechatron resume {out}"
        err_console.print(f"[yellow]interrupted[/yellow]; continue with: {escape(hint)}")
        raise typer.Exit(130) from None
    finally:
        hide()
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _write_front(out: Path, plot: Path) -> None:
    from mechatron.experiments import load_front
    from mechatron.plotting import plot_front

    F, names = load_front(out)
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
    algorithm: str = typer.Option("moeed", "--algorithm", help="moeed or mode (MOEED with eef = 1)."),
    evaluations: int = typer.Option(..., "--evaluations", "-n", help="Evaluation budget (e.g. 960000)."),
    seed: int = typer.Option(..., "--seed", help="Random seed (non-negative integer)."),
    out: Path = typer.Option(..., "--out", "-o", help="Run directory (must not hold a run yet)."),
    eef: Optional[float] = typer.Option(None, "--eef", help="MOEED: share of generations before the exhaustive "
                                                            "exploitation, in (0, 1) (default 0.54)."),
    pop_size: Optional[int] = typer.Option(None, "--pop-size", help="Base population BP (default 100)."),
    second_pop_size: Optional[int] = typer.Option(None, "--second-pop-size",
                                                  help="MOEED: phase-2 trials per generation BP2 (default 200)."),
    variant: Optional[Variant] = typer.Option(None, "--variant", help="serial-parallel-3dof bounds variant "
                                                                      "(default corrected)."),
    integrator: Optional[Integrator] = typer.Option(None, "--integrator",
                                                    help="serial-parallel-3dof integrator (default euler)."),
    checkpoint_seconds: float = typer.Option(60.0, "--checkpoint-seconds", help="Checkpoint interval (s)."),
    checkpoint_generations: Optional[int] = typer.Option(None, "--checkpoint-generations",
                                                         help="Also checkpoint every this many generations."),
) -> None:
    """Run MOEED or MODE to a budget in a resumable run directory (run.json, checkpoint.pkl,
    history.csv, pareto.csv). Continue an interrupted run with `mechatron resume`."""
    from mechatron.experiments import RunConfig, start_run

    options = {k: v for k, v in (("eef", eef), ("pop_size", pop_size), ("second_pop_size", second_pop_size))
               if v is not None}
    problem_options = {k: v.value for k, v in (("variant", variant), ("integrator", integrator)) if v is not None}
    if problem_options and problem_name.startswith("pymoo:"):
        raise _fail(f"--{' and --'.join(problem_options)} apply to mechatron problems "
                    f"({', '.join(problem_names())}), not to {problem_name}")
    try:
        config = RunConfig(problem=problem_name, problem_options=problem_options, algorithm=algorithm,
                           algorithm_options=options, evaluations=evaluations, seed=seed,
                           checkpoint_seconds=checkpoint_seconds, checkpoint_generations=checkpoint_generations)
        config.build_problem()
    except ValueError as error:
        raise _fail(str(error)) from None
    total = config.engine_config().evaluations()
    console.print(f"[bold]{config.algorithm}[/bold] on {escape(config.problem)} · {evaluations:,} evaluations "
                  f"· seed {seed} · {escape(str(out))}")
    summary = _drive(lambda update: start_run(config, out, progress=update), total, config.algorithm, out)
    _print_summary(summary)


@app.command()
def resume(
    out: Path = typer.Argument(..., metavar="RUN_DIR", help="Run directory written by optimize or demo."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Also write the front figure (PNG, PDF, SVG)."),
) -> None:
    """Continue an interrupted run from its last checkpoint (a completed run is left as it is)."""
    from mechatron.experiments import RunConfig, RunError, read_run_info, resume_run

    _refuse_missing_folders(plot)  # before resuming, so a typo costs nothing
    total = None
    try:
        info = read_run_info(out)
        total = RunConfig.from_dict(info["config"]).engine_config().evaluations()
    except (RunError, ValueError):
        pass  # resume_run reports what is wrong (or resumes from the checkpoint alone)
    summary = _drive(lambda update: resume_run(out, progress=update), total, "resume", out)
    if summary.already_complete:
        console.print(escape(summary.message))
    _print_summary(summary)
    if plot is not None:
        _write_front(out, plot)


@app.command()
def demo(
    out: Path = typer.Option(Path("runs/demo"), "--out", "-o", help="Run directory (must not hold a run yet)."),
    evaluations: int = typer.Option(DEMO_EVALUATIONS, "--evaluations", "-n", help="Evaluation budget."),
) -> None:
    """A three-minute MOEED run on serial-parallel-3dof (eef 0.54, seed 1, BP 100, BP2 200), writing the
    run files and front.png. The default budget (960,000 evaluations, 6,575 generations) took 3 min 14 s
    wall time on a 2-core machine, about 10 s of numba compilation included. An --out that already holds a run is an error (nothing is touched): choose another
    --out, or finish an interrupted demo with `mechatron resume DIR --plot DIR/front.png`."""
    from mechatron.experiments import RunConfig, start_run

    try:
        config = RunConfig(problem="serial-parallel-3dof", algorithm="moeed", algorithm_options={"eef": 0.54},
                           evaluations=evaluations, seed=1)
    except ValueError as error:
        raise _fail(str(error)) from None
    console.print(f"[bold]demo[/bold] · MOEED on serial-parallel-3dof · {evaluations:,} evaluations · seed 1 "
                  f"· {escape(str(out))}")
    summary = _drive(lambda update: start_run(config, out, progress=update),
                     config.engine_config().evaluations(), "moeed", out)
    _print_summary(summary)
    _write_front(out, out / "front.png")


@app.command()
def reproduce(
    paper: str = typer.Argument(..., help="Which paper: paper1 (seed 000, MOEED vs MODE)."),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder (runs, tables, figures, summary.md)."),
    scale: float = typer.Option(1.0, "--scale", help="Share of the paper's generations (1 = 960,000 evaluations)."),
    runs: int = typer.Option(5, "--runs", help="Runs (seeds 1..R) per experiment (paper: 5)."),
) -> None:
    """Reproduce seed 000 section 4: experiments 1-5, Tables 2-6, Figs. 3-7 and a claim-by-claim summary.

    Every run is a resumable run directory under OUT/expK/runR: rerunning the command continues an
    interrupted reproduction and skips the finished runs."""
    import sys

    from mechatron.experiments import paper1
    from mechatron.plotting import plot_fronts, plot_link_shapes, plot_tracking

    if paper != "paper1":
        raise _fail(f"unknown paper {paper!r}; valid: paper1")
    try:
        plan = list(paper1.planned_runs(out, scale, runs))
    except ValueError as error:
        raise _fail(str(error)) from None
    for k, (name, config, run_dir) in enumerate(plan, start=1):
        console.print(f"[bold]{name}[/bold] run {config.seed} ({k}/{len(plan)}) · {config.algorithm} "
                      f"{config.algorithm_options} · {config.evaluations:,} evaluations")
        summary = _drive(lambda update: paper1.run_one(config, run_dir, progress=update),
                         config.engine_config().evaluations(), f"{name}/run{config.seed}", run_dir,
                         resume_hint=f"mechatron reproduce paper1 --scale {scale} --runs {runs} --out {out}")
        console.print(f"  {summary.status}: archive {summary.archive_size}, {summary.elapsed_seconds:,.0f} s")
    console.print("analysing ...")
    results = paper1.analyse(out, scale, runs)
    figures = {}
    marks = {f"paper {label}": target for label, target in paper1.MARKERS.items()}
    fronts = {name: results["filtered"][name] for name, *_ in paper1.EXPERIMENTS}
    plot_fronts(fronts, path=out / "fig3_filtered_fronts.png", title="filtered Pareto fronts (Fig. 3)")
    figures["Fig. 3, filtered fronts"] = "fig3_filtered_fronts.png"
    ours = {f"ours {label}": m["F"] for label, m in results["marked"].items()}
    plot_fronts({"exp2": results["filtered"]["exp2"]}, path=out / "fig4_marked.png", marks={**marks, **ours},
                title="experiment 2 and the marked designs (Fig. 4)")
    figures["Fig. 4, marked designs"] = "fig4_marked.png"
    problem = get_problem("serial-parallel-3dof")
    for label, m in results["marked"].items():
        x = np.asarray(m["x"])[None]
        plot_tracking(problem.simulate(x, record=True), problem, path=out / f"fig5_6_{label}.png")
        plot_link_shapes(problem.link_shapes(x), path=out / f"fig7_{label}_links.png")
        figures[f"Figs. 5-6, {label} path and torques"] = f"fig5_6_{label}.png"
        figures[f"Fig. 7, {label} link shapes"] = f"fig7_{label}_links.png"
    command = "mechatron reproduce " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else \
        f"mechatron reproduce paper1 --scale {scale} --runs {runs} --out {out}"
    summary_path = paper1.write_report(results, out, command, figures)
    console.print(f"summary written to {escape(str(summary_path))}")


if __name__ == "__main__":  # pragma: no cover
    app()
