"""The explorer (:mod:`mechatron.explore`): ``mechatron explore``."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import typer
from rich.markup import escape
from mechatron.cli.runs import DEMO_EVALUATIONS
from mechatron.cli.common import _check_new_run, _fail, app, console, err_console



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
