"""First use (issue 20, point 5): a kernel compiled rather than loaded from the cache is announced
("compiling the NAME kernel ... (first use, cached afterwards)") through the hook the command line
sets (or the log), and a kernel loaded from the disk cache is not. Each step runs in a fresh process
on a tiny loop (the extending guide's one-link arm) with its own empty kernel cache."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

from mechatron.examples import one_link_arm
from mechatron.simulation import CACHE_ENV

SCRIPT = textwrap.dedent('''
    import json, logging
    import numpy as np
    import toy_parts as p
    from mechatron.controllers import joint_pid
    from mechatron.simulation import (ClosedLoop, SimulationSettings, name_closed_loop, set_compile_notice,
                                      simulate_batch, tracking_and_effort_cost)

    notices, logged = [], []
    class Keep(logging.Handler):
        def emit(self, record):
            logged.append(record.getMessage())
    logging.getLogger("mechatron.simulation.compile").addHandler(Keep())
    logging.getLogger("mechatron.simulation.compile").setLevel(logging.INFO)
    loop = ClosedLoop(reference=p.reference, output=p.output, control=joint_pid, dynamics=p.dynamics,
                      running_cost=tracking_and_effort_cost, n_joints=1, n_outputs=1, n_inputs=1, n_costs=2,
                      n_parameters=6)
    name_closed_loop(loop, "one-link-arm")
    settings = SimulationSettings(initial_state=(0.0, 0.0, 0.0), input_limit=(5.0,), dt=0.01, final_time=0.5)
    theta = np.array([[1.0, 0.2, 0.01, 20.0, 1.0, 2.0]])
    simulate_batch(loop, theta, settings)  # no hook: the log
    first_log = list(logged)
    set_compile_notice(notices.append)
    simulate_batch(loop, theta, settings)  # the same kernel again: nothing
    again = list(notices)
    simulate_batch(loop, theta, settings, record=True)  # the same kernel, record on: no new compile
    print(json.dumps({"log": first_log, "again": again, "notices": notices, "logged": logged}))
''')


def _run(tmp_path, cache):
    env = {**os.environ, CACHE_ENV: str(cache),
           "PYTHONPATH": os.pathsep.join([str(tmp_path / "parts"), str(Path(__file__).parents[1] / "src"),
                                          os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_compile_is_announced_on_a_cold_cache_and_not_on_a_warm_one(tmp_path):
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "toy_parts.py").write_text(Path(one_link_arm.__file__).read_text())
    cold = _run(tmp_path, tmp_path / "cache")
    assert cold["log"] == ["compiling the one-link-arm kernel ... (first use, cached afterwards)"]
    assert cold["again"] == [] and cold["notices"] == [] and cold["logged"] == cold["log"]
    warm = _run(tmp_path, tmp_path / "cache")  # a second process: loaded from the disk cache
    assert warm == {"log": [], "again": [], "notices": [], "logged": []}
    uncached = _run(tmp_path, "none")  # no disk cache: compiled in every process, and said so
    assert uncached["log"] == ["compiling the one-link-arm kernel ... (first use, not cached on disk: "
                               "MECHATRON_CACHE_DIR is off)"]


def test_the_command_line_prints_the_notice_on_stderr(capsys):
    from mechatron.cli import common
    from mechatron.simulation import set_compile_notice

    previous = set_compile_notice(None)
    try:
        common.main()
        assert set_compile_notice(None) is common._compile_notice  # the CLI's callback set the hook
        common._compile_notice("compiling the x kernel ... (first use, cached afterwards)")
    finally:
        set_compile_notice(previous)
    captured = capsys.readouterr()
    assert captured.out == "" and "compiling the x kernel ... (first use, cached afterwards)" in captured.err


def test_get_problem_names_its_loop():
    from mechatron.problems import get_problem
    from mechatron.simulation.batch import _LOOP_NAMES

    problem = get_problem("serial-parallel-3dof")
    assert _LOOP_NAMES[problem.closed_loop] == "serial-parallel-3dof"


def test_the_notice_names_the_lane_and_the_complex_step_kernels():
    import numba
    import numpy as np

    from mechatron.simulation import _call_kernel, set_compile_notice

    @numba.njit
    def fake(thetas, out):  # stands in for a kernel: any dispatcher, compiled on its first call per dtype
        out[0] = thetas[0, 0].real

    notices = []
    previous = set_compile_notice(notices.append)
    try:
        _call_kernel(fake, None, np.ones((1, 1)), np.zeros(1), lanes=True)
        _call_kernel(fake, None, np.ones((1, 1)), np.zeros(1), lanes=True)  # compiled: silent
        _call_kernel(fake, None, np.ones((1, 1), dtype=complex), np.zeros(1))
        _call_kernel(fake, None, np.ones((1, 1), dtype=np.float32), np.zeros(1), what="five-bar sensitivity kernel")
    finally:
        set_compile_notice(previous)
    off = "(first use, not cached on disk: MECHATRON_CACHE_DIR is off)"  # a dispatcher without cache=True
    assert notices == [f"compiling the closed-loop lane kernel ... {off}",
                       f"compiling the closed-loop complex-step kernel ... {off}",
                       f"compiling the five-bar sensitivity kernel ... {off}"]
