"""The compiled kernel is cached on disk (mechatron.simulation.kernel_cache_dir) and invalidated
when the code of a part changes. Each step runs in a fresh process, as a second command would."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mechatron.examples import one_link_arm
from mechatron.simulation import CACHE_ENV, kernel_cache_dir

# the parts of the extending guide's one-link arm, copied to a module the test may edit
PARTS = Path(one_link_arm.__file__).read_text()

SCRIPT = textwrap.dedent('''
    import json, sys
    import numpy as np
    import toy_parts as p
    from mechatron.controllers import joint_pid
    from mechatron.simulation import (ClosedLoop, SimulationSettings, compile_closed_loop, simulate_batch,
                                      tracking_and_effort_cost)

    loop = ClosedLoop(reference=p.reference, output=p.output, control=joint_pid, dynamics=p.dynamics,
                      running_cost=tracking_and_effort_cost, n_joints=1, n_outputs=1, n_inputs=1, n_costs=2,
                      n_parameters=6)
    settings = SimulationSettings(initial_state=(0.0, 0.0, 0.0), input_limit=(5.0,), dt=0.01, final_time=0.5)
    out = simulate_batch(loop, np.array([[1.0, 0.2, 0.01, 20.0, 1.0, 2.0]]), settings)
    kernel = compile_closed_loop(loop)
    print(json.dumps({"costs": out.costs[0].tolist(), "module": kernel.py_func.__module__,
                      "hits": sum(kernel.stats.cache_hits.values())}))
''')


def _run(tmp_path):
    env = {**os.environ, CACHE_ENV: str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join([str(tmp_path / "parts"), str(Path(__file__).parents[1] / "src"),
                                          os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_second_process_loads_the_kernel_and_a_changed_part_recompiles(tmp_path):
    (tmp_path / "parts").mkdir()
    parts = tmp_path / "parts" / "toy_parts.py"
    parts.write_text(PARTS)
    first = _run(tmp_path)
    assert first["module"].startswith("mechatron_kernel_") and first["hits"] == 0  # compiled
    assert (tmp_path / "cache" / "kernels" / f"{first['module']}.py").is_file()
    second = _run(tmp_path)
    assert second["module"] == first["module"] and second["hits"] >= 1  # loaded from disk
    assert second["costs"] == first["costs"]
    assert "GRAVITY = 9.81" in PARTS
    parts.write_text(PARTS.replace("GRAVITY = 9.81", "GRAVITY = 19.62"))  # the code of a part changes
    third = _run(tmp_path)
    assert third["module"] != first["module"] and third["hits"] == 0  # a new kernel, compiled afresh
    assert third["costs"] != first["costs"]


def test_cache_dir_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    assert kernel_cache_dir() == tmp_path
    monkeypatch.setenv(CACHE_ENV, "none")
    assert kernel_cache_dir() is None
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert kernel_cache_dir() == tmp_path / "mechatron"
