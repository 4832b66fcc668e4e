"""Optimisation runs (:mod:`mechatron.experiments`): ``optimize``, ``resume``, ``export`` and ``demo``."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Optional

import typer
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn
from rich.table import Table

from mechatron.problems import get_problem, problem_names
from mechatron.algorithms.hybrid import HybridConfig
from mechatron.algorithms.moeed import MOEEDConfig
from mechatron.cli.common import Integrator, Variant, _LOCAL_CLUSTER_HELP, _ROBUST_HELP, _SCHEDULER_HELP, _check_new_run, _check_outputs, _check_plot, _cluster, _fail, _fmt, _robust_problem, app, console, err_console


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
    share = getattr(summary, "evaluation_share", None)
    if share is not None:
        table.add_row("evaluating", f"{summary.evaluation_seconds:,.1f} s ({100 * share:.0f}% of the wall time)")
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
                                         help="moeed, mode: paper (seed 000's algorithm, default), improved "
                                              "(GDE3 selection in phase 1, CR 0.3, eef 0.9) or improved-2 (improved "
                                              "+ SHADE F and CR, epsilon constraints; docs/moeed-improved.md)."),
    pop_size: Optional[int] = typer.Option(None, "--pop-size", "--population",
                                           help="Population: MOEED's base population BP, the hybrid's NP "
                                                f"(default {MOEEDConfig.pop_size})."),
    second_pop_size: Optional[int] = typer.Option(None, "--second-pop-size",
                                                  help=f"MOEED: phase-2 trials per generation BP2 (default "
                                                       f"{MOEEDConfig.second_pop_size})."),
    variant: Optional[Variant] = typer.Option(None, "--variant", metavar="VARIANT",
                                              help="serial-parallel-3dof bounds variant: corrected (default) or "
                                                   "as-printed."),
    integrator: Optional[Integrator] = typer.Option(None, "--integrator",
                                                    help="serial-parallel-3dof integrator (default euler)."),
    switch_generation: Optional[int] = typer.Option(None, "--switch-generation",
                                                    help="hybrid: DE generations before the SQP (G_max, "
                                                         ">= 1; instead of --evaluations)."),
    sqp_max_iter: Optional[int] = typer.Option(None, "--sqp-max-iter",
                                               help=f"hybrid: SQP iterations (default {HybridConfig.sqp_max_iter}; "
                                                    f"0 = DE alone)."),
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
        size = pop_size if pop_size is not None else HybridConfig.pop_size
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
    accept_kernel_change: bool = typer.Option(
        False, "--accept-kernel-change",
        help="Continue a run recorded on a retired kernel on the current one (results change at rounding "
             "level) and record the change in run.json (kernel_changes); without it such a run is refused. "
             "No effect on a run recorded on the current kernel."),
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
    summary = _drive(lambda update: resume_run(out, progress=update, restart=restart,
                                                    accept_kernel_change=accept_kernel_change), total, "resume", out)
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
