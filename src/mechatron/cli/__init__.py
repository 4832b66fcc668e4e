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

The app is assembled here: :mod:`.common` holds it, and each module of commands registers its
own on import, in the order ``mechatron --help`` lists them (evaluate, bench, optimize, resume,
export, demo, reproduce, study, explore, compare).
"""

from __future__ import annotations

from mechatron.cli.common import (  # noqa: F401
    _reflow, _Group, app, console, err_console, Variant, Integrator, _fail, _check_problem, _version,
    main, _check_plot, _SCHEDULER_HELP, _LOCAL_CLUSTER_HELP, _cluster, _check_new_run, _fmt,
    _check_outputs, _FORCE_HELP, _ROBUST_HELP, _robust_problem, _print_robust, _one_of
)
from mechatron.cli.evaluate import (  # noqa: F401
    _FAILURE_WHY, _failure_advice, evaluate, _evaluate_robust, bench
)
from mechatron.cli.runs import (  # noqa: F401
    DEMO_EVALUATIONS, _run_progress, _options_text, _best_text, _print_summary, _warn, STOP_SIGNALS,
    _stop_signals, _stop_code, _drive, _write_front, optimize, resume, export, demo
)
from mechatron.cli.reproduce import (  # noqa: F401
    reproduce, _run_on_cluster, _reproduce_paper1_runs, _finish_paper1, study, _reproduce_paper2
)
from mechatron.cli.explore import (  # noqa: F401
    DEMO_DIR, explore, _start_demo_in_background
)
from mechatron.cli.compare import (  # noqa: F401
    compare
)
