"""Resumable optimisation runs (mechatron.experiments): files, determinism, resume, safety, CLI.

Most runs are MOEED on pymoo's ZDT1 with small budgets (a fraction of a second each);
one short run and the demo command use serial-parallel-3dof (numba compilation, ~10 s
once per session).
"""

import csv
import fcntl
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from mechatron import __version__
from mechatron.cli import app
from mechatron.experiments import (
    CheckpointError,
    RunConfig,
    RunExistsError,
    RunInUseError,
    load_checkpoint,
    read_run_info,
    resume_run,
    start_run,
)

runner = CliRunner()
RUN_FILES = ("run.json", "checkpoint.npz", "history.csv", "pareto.csv")
ZDT1 = RunConfig(problem="pymoo:zdt1", evaluations=3000, seed=1,
                 algorithm_options={"pop_size": 20, "second_pop_size": 40})


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _history_without_time(path):
    return [{k: v for k, v in row.items() if k != "elapsed_seconds"} for row in _rows(path)]


def _snapshot(directory):
    """Bytes and mtimes of every file in ``directory`` (names included)."""
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(directory.iterdir()) if p.is_file()}


class _Stop(KeyboardInterrupt):
    pass


def _stop_after(generations):
    def progress(row):
        if row["generation"] >= generations:
            raise _Stop

    return progress


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted ZDT1 run: (directory, summary)."""
    out = tmp_path_factory.mktemp("reference") / "run"
    return out, start_run(ZDT1, out)


# -- a complete run --------------------------------------------------------------------------
def test_run_completes_and_writes_all_files(reference):
    out, summary = reference
    assert summary.status == "complete" and not summary.already_complete
    for name in RUN_FILES:
        assert (out / name).is_file(), name
    assert summary.paths["pareto"] == out / "pareto.csv"
    engine = ZDT1.engine_config()
    assert summary.generations == engine.max_generations
    assert summary.evaluations == engine.evaluations() >= ZDT1.evaluations
    pareto = _rows(out / "pareto.csv")
    assert len(pareto) == summary.archive_size > 0
    assert list(pareto[0]) == [f"x{k}" for k in range(1, 31)] + ["f1", "f2"]
    history = _rows(out / "history.csv")
    assert len(history) == summary.generations + 1  # the initial population's row included
    assert int(history[-1]["evaluations"]) == summary.evaluations
    assert int(history[-1]["archive_size"]) == summary.archive_size
    assert list(history[0])[-1] == "elapsed_seconds"

    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "complete"
    assert info["seed"] == 1 and info["config"] == ZDT1.to_dict()
    assert info["mechatron_version"] == __version__
    assert set(info["versions"]) >= {"mechatron", "numpy", "numba", "pymoo"}
    assert info["engine_config"]["max_generations"] == engine.max_generations
    assert info["engine_config"]["eef"] == 0.54 and info["engine_config"]["pop_size"] == 20
    assert info["summary"]["archive_size"] == summary.archive_size
    assert info["timings"]["finished"] is not None

    checkpoint = load_checkpoint(out / "checkpoint.npz")
    assert checkpoint["state"].generation == summary.generations
    assert len(checkpoint["history"]) == len(history)


def test_short_run_on_serial_parallel_3dof(tmp_path):
    config = RunConfig(problem="serial-parallel-3dof", problem_options={"variant": "corrected"}, evaluations=1000,
                       seed=3, algorithm_options={"pop_size": 20, "second_pop_size": 40})
    summary = start_run(config, tmp_path / "run")
    info = read_run_info(tmp_path / "run")
    assert info["problem"]["variant"] == "corrected" and info["problem"]["integrator"] == "euler"
    assert len(info["problem"]["corrections"]) == 8
    assert info["objective_names"] == ["J1", "J2"] and len(info["variable_names"]) == 64
    with open(tmp_path / "run" / "pareto.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    header = rows[0]
    assert len(rows) - 1 == summary.archive_size
    assert header[:2] == ["a1", "a2"] and header[64:66] == ["J1", "J2"]
    for name in ("mass", "com_distance", "com_angle", "inertia", "length"):
        assert [f"{name}_{k}" for k in range(1, 6)] == [h for h in header if h.startswith(name + "_")]
    assert [h for h in header if h.startswith("gains_")] == [f"gains_{k}" for k in range(1, 10)]
    assert int(_rows(tmp_path / "run" / "history.csv")[-1]["evaluations"]) == summary.evaluations


# -- determinism -------------------------------------------------------------------------------
def test_same_seed_same_front_other_seed_other_front(reference, tmp_path):
    out, _ = reference
    start_run(ZDT1, tmp_path / "again")
    assert (tmp_path / "again" / "pareto.csv").read_bytes() == (out / "pareto.csv").read_bytes()
    assert _history_without_time(tmp_path / "again" / "history.csv") == _history_without_time(out / "history.csv")
    start_run(replace(ZDT1, seed=2), tmp_path / "other")
    assert (tmp_path / "other" / "pareto.csv").read_bytes() != (out / "pareto.csv").read_bytes()


def test_checkpoint_schedule_does_not_change_results(reference, tmp_path):
    out, _ = reference
    start_run(replace(ZDT1, checkpoint_generations=1, checkpoint_seconds=1e-9), tmp_path / "often")
    assert (tmp_path / "often" / "pareto.csv").read_bytes() == (out / "pareto.csv").read_bytes()


# -- resume ------------------------------------------------------------------------------------
def test_resume_after_sigkill_is_identical(reference, tmp_path):
    out, _ = reference
    run = tmp_path / "killed"
    config = replace(ZDT1, checkpoint_generations=1)
    code = textwrap.dedent(f"""
        import time
        from mechatron.experiments import RunConfig, start_run
        config = RunConfig.from_dict({config.to_dict()!r})
        start_run(config, {str(run)!r}, progress=lambda row: time.sleep(0.02))  # slow enough to be killed
    """)
    process = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and process.poll() is None:
            history = run / "history.csv"
            if (run / "checkpoint.npz").exists() and history.exists() and len(history.read_text().splitlines()) > 15:
                break
            time.sleep(0.01)
        assert process.poll() is None, "the run ended before it could be killed"
        os.kill(process.pid, signal.SIGKILL)
        process.wait(30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == -signal.SIGKILL
    assert read_run_info(run)["status"] == "running" and not (run / "pareto.csv").exists()
    saved = load_checkpoint(run / "checkpoint.npz")
    assert 10 <= saved["state"].generation < ZDT1.engine_config().max_generations

    summary = resume_run(run)
    assert summary.status == "complete"
    assert (run / "pareto.csv").read_bytes() == (out / "pareto.csv").read_bytes()
    assert _history_without_time(run / "history.csv") == _history_without_time(out / "history.csv")
    assert read_run_info(run)["timings"]["sessions"] == 2
    assert not list(run.glob(".*.tmp"))


def test_resume_after_interrupt_in_process(reference, tmp_path):
    out, _ = reference
    run = tmp_path / "interrupted"
    with pytest.raises(_Stop):
        start_run(ZDT1, run, progress=_stop_after(30))  # no periodic checkpoint: the interrupt saves one
    assert read_run_info(run)["status"] == "interrupted"
    saved = load_checkpoint(run / "checkpoint.npz")
    assert saved["state"].generation == 30
    assert len(_rows(run / "history.csv")) == len(saved["history"]) == 31  # history matches the checkpoint
    assert not (run / "pareto.csv").exists()

    seen = []
    summary = resume_run(run, progress=lambda row: seen.append(row["generation"]))
    assert seen[0] == 31 and seen[-1] == summary.generations
    assert (run / "pareto.csv").read_bytes() == (out / "pareto.csv").read_bytes()
    assert _history_without_time(run / "history.csv") == _history_without_time(out / "history.csv")


def test_resume_twice_interrupted_and_before_first_checkpoint(reference, tmp_path):
    out, _ = reference
    run = tmp_path / "run"
    with pytest.raises(_Stop):
        start_run(ZDT1, run, progress=_stop_after(10))
    with pytest.raises(_Stop):
        resume_run(run, progress=_stop_after(70))  # into phase 2
    assert load_checkpoint(run / "checkpoint.npz")["state"].generation == 70
    resume_run(run)
    assert (run / "pareto.csv").read_bytes() == (out / "pareto.csv").read_bytes()

    # killed before its first checkpoint: only run.json is there; resume starts over, same result
    fresh = tmp_path / "fresh"
    with pytest.raises(_Stop):
        start_run(ZDT1, fresh, progress=_stop_after(5))
    for name in ("checkpoint.npz", "front_live.npz", "history.csv"):  # what its first checkpoint wrote
        (fresh / name).unlink()
    resume_run(fresh)
    assert (fresh / "pareto.csv").read_bytes() == (out / "pareto.csv").read_bytes()


def test_resume_of_a_complete_run_changes_nothing(reference):
    out, first = reference
    before = _snapshot(out)
    summary = resume_run(out)
    assert summary.already_complete and "already complete" in summary.message
    assert (summary.generations, summary.evaluations, summary.archive_size) == \
        (first.generations, first.evaluations, first.archive_size)
    after = _snapshot(out)
    assert {k: v for k, v in after.items() if k != ".lock"} == {k: v for k, v in before.items() if k != ".lock"}


# -- safety ------------------------------------------------------------------------------------
def test_start_into_a_used_directory_touches_nothing(reference, tmp_path):
    out, _ = reference
    before = _snapshot(out)
    with pytest.raises(RunExistsError, match="resume") as error:
        start_run(ZDT1, out)
    assert str(out) in str(error.value) and "--out" in str(error.value)
    assert _snapshot(out) == before

    partial = tmp_path / "partial"  # a checkpoint alone is a run too
    partial.mkdir()
    (partial / "checkpoint.npz").write_bytes(b"anything")
    before = _snapshot(partial)
    with pytest.raises(RunExistsError):
        start_run(ZDT1, partial)
    assert _snapshot(partial) == before


def test_locked_directory_is_in_use(reference, tmp_path):
    out, _ = reference
    for directory in (tmp_path / "empty", out):
        directory.mkdir(exist_ok=True)
        fd = os.open(directory / ".lock", os.O_RDWR | os.O_CREAT)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            with pytest.raises(RunInUseError, match="is in use"):
                start_run(ZDT1, directory)
            if directory == out:
                with pytest.raises(RunInUseError, match=f"run directory {out} is in use"):
                    resume_run(out)
        finally:
            os.close(fd)
    assert not (tmp_path / "empty" / "run.json").exists()
    start_run(ZDT1, tmp_path / "empty")  # free again


def test_corrupt_checkpoint_is_reported_and_left_alone(tmp_path):
    run = tmp_path / "run"
    with pytest.raises(_Stop):
        start_run(ZDT1, run, progress=_stop_after(20))
    checkpoint = run / "checkpoint.npz"
    data = checkpoint.read_bytes()
    for damaged in (data[: len(data) // 2], data[:-1], data[:100] + bytes([data[100] ^ 0xFF]) + data[101:],
                    data[: len(data) - 40] + bytes(40), b""):
        checkpoint.write_bytes(damaged)
        before = _snapshot(run)
        with pytest.raises(CheckpointError, match="checkpoint.npz") as error:
            resume_run(run)
        assert "untouched" in str(error.value) or "corrupt" in str(error.value)
        assert _snapshot(run) == before
    checkpoint.write_bytes(data)  # restored: resumes
    assert resume_run(run).status == "complete"


def test_run_json_and_checkpoint_of_different_runs_are_refused(tmp_path):
    """A checkpoint copied in from another run (seed 2) does not match run.json (seed 1)."""
    run, other = tmp_path / "run", tmp_path / "other"
    with pytest.raises(_Stop):
        start_run(ZDT1, run, progress=_stop_after(10))
    with pytest.raises(_Stop):
        start_run(replace(ZDT1, seed=2), other, progress=_stop_after(10))
    (run / "checkpoint.npz").write_bytes((other / "checkpoint.npz").read_bytes())
    before = _snapshot(run)
    with pytest.raises(CheckpointError, match="describe different runs; nothing was changed") as error:
        resume_run(run)
    assert str(run / "run.json") in str(error.value) and str(run / "checkpoint.npz") in str(error.value)
    assert _snapshot(run) == before


def test_checkpoint_of_another_format_version_is_refused(tmp_path):
    """A well-formed checkpoint (digest intact) of format version 3 names both versions; nothing changes."""
    from mechatron.experiments.runner import CHECKPOINT_FORMAT, CHECKPOINT_VERSION
    from mechatron.statedata import data_file_bytes, read_data_file

    run = tmp_path / "run"
    with pytest.raises(_Stop):
        start_run(ZDT1, run, progress=_stop_after(10))
    checkpoint = run / "checkpoint.npz"
    assert CHECKPOINT_VERSION == 2
    tree = read_data_file(checkpoint.read_bytes(), CHECKPOINT_FORMAT, CHECKPOINT_VERSION)
    checkpoint.write_bytes(data_file_bytes(tree, CHECKPOINT_FORMAT, 3))
    before = _snapshot(run)
    with pytest.raises(CheckpointError, match=r"checkpoint.npz cannot be used: it has format version 3; "
                                              r"this mechatron reads version 2"):
        resume_run(run)
    assert _snapshot(run) == before


def test_kill_mid_write_leaves_a_temporary_that_resume_removes(reference, tmp_path):
    """SIGKILL while the third checkpoint is being written (half its bytes in the temporary file,
    not yet renamed): the previous checkpoint is intact, resume removes the stale temporary and
    finishes with the uninterrupted run's front."""
    out, _ = reference
    run = tmp_path / "killed"
    config = replace(ZDT1, checkpoint_generations=5)
    code = textwrap.dedent(f"""
        import os, signal
        from pathlib import Path
        from mechatron.experiments import RunConfig, start_run
        real_replace, calls = os.replace, []
        def replace_then_die(src, dst):
            if Path(dst).name == "checkpoint.npz":
                calls.append(dst)
                if len(calls) == 3:  # a kill mid-write: the temporary holds half the new checkpoint
                    data = Path(src).read_bytes()
                    Path(src).write_bytes(data[: len(data) // 2])
                    os.kill(os.getpid(), signal.SIGKILL)
            real_replace(src, dst)
        os.replace = replace_then_die
        start_run(RunConfig.from_dict({config.to_dict()!r}), {str(run)!r})
    """)
    process = subprocess.run([sys.executable, "-c", code], timeout=300)
    assert process.returncode == -signal.SIGKILL
    stale = list(run.glob(".checkpoint.npz.*.tmp"))
    assert len(stale) == 1 and stale[0].stat().st_size > 0
    assert 0 < load_checkpoint(run / "checkpoint.npz")["state"].generation < 15  # the second one, intact
    summary = resume_run(run)
    assert summary.status == "complete"
    assert not list(run.glob(".*.tmp"))
    assert (run / "pareto.csv").read_bytes() == (out / "pareto.csv").read_bytes()


# -- validation --------------------------------------------------------------------------------
@pytest.mark.parametrize("changes, message", [
    ({"algorithm_options": {"eef": 1.5}}, r"eef must be in \(0, 1\)"),
    ({"algorithm_options": {"eef": 0.0}}, r"eef must be in \(0, 1\)"),
    ({"evaluations": -5}, "evaluations must be a positive integer"),
    ({"evaluations": 0}, "evaluations must be a positive integer"),
    ({"algorithm": "nsga9"}, "unknown algorithm 'nsga9'; valid names: moeed, mode"),
    ({"problem": "no-such-problem"}, "unknown problem 'no-such-problem'; valid names: .*serial-parallel-3dof"),
    ({"algorithm_options": {"pop_size": 3}}, r"pop_size: population too small for rand/1 \(needs >= 4\)"),
    ({"algorithm_options": {"popsize": 30}}, "unknown option.*'popsize'.*valid options: pop_size"),
    ({"algorithm_options": {"max_generations": 30}}, "max_generations is derived from evaluations"),
    ({"algorithm": "mode", "algorithm_options": {"eef": 0.5}}, "mode has no eef option"),
    ({"algorithm_options": {"bound_handling": "bounce"}}, "bound_handling must be one of"),
    ({"seed": -1}, "seed must be a non-negative integer"),
    ({"checkpoint_seconds": 0}, "checkpoint_seconds must be a positive number"),
    ({"checkpoint_generations": 0}, "checkpoint_generations must be a positive integer"),
])
def test_bad_options_name_the_field(changes, message):
    with pytest.raises(ValueError, match=message):
        replace(ZDT1, **changes)


def test_bad_problem_options_fail_before_touching_the_directory(tmp_path):
    for config, message in (
            (RunConfig(problem="pymoo:nosuch", evaluations=200, seed=1), "unknown pymoo test problem 'nosuch'"),
            (RunConfig(problem="serial-parallel-3dof", problem_options={"variant": "x"}, evaluations=200, seed=1),
             "problem_options: variant must be one of")):
        with pytest.raises(ValueError, match=message):
            start_run(config, tmp_path / "never")
    assert not (tmp_path / "never").exists()


def test_mode_runs_with_eef_one(tmp_path):
    config = RunConfig(problem="pymoo:zdt1", algorithm="mode", evaluations=1000, seed=1,
                       algorithm_options={"pop_size": 20})
    assert config.engine_config().eef == 1.0
    summary = start_run(config, tmp_path / "mode")
    assert summary.evaluations == 1000 and summary.generations == 49
    assert {row["phase"] for row in _rows(tmp_path / "mode" / "history.csv")} == {"0", "1"}


# -- command line ------------------------------------------------------------------------------
def test_cli_optimize_resume_and_errors(tmp_path):
    out = tmp_path / "cli"
    args = ["optimize", "--problem", "pymoo:zdt1", "--evaluations", "600", "--seed", "1", "--out", str(out),
            "--pop-size", "10", "--second-pop-size", "20"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert (out / "pareto.csv").is_file() and "complete" in result.output
    assert read_run_info(out)["config"]["algorithm_options"] == {"pop_size": 10, "second_pop_size": 20}

    again = runner.invoke(app, args)  # the directory holds a run now
    assert again.exit_code == 2 and "mechatron resume" in again.output

    resumed = runner.invoke(app, ["resume", str(out)])
    assert resumed.exit_code == 0 and "already complete" in resumed.output

    bad = runner.invoke(app, ["optimize", "--problem", "pymoo:zdt1", "--evaluations", "600", "--seed", "1",
                              "--out", str(tmp_path / "bad"), "--eef", "1.5"])
    assert bad.exit_code == 2 and "eef must be in (0, 1)" in bad.output
    assert not (tmp_path / "bad").exists()
    bad = runner.invoke(app, ["optimize", "--problem", "pymoo:zdt1", "--algorithm", "cmaes", "--evaluations",
                              "600", "--seed", "1", "--out", str(tmp_path / "bad")])
    assert bad.exit_code == 2 and "valid names: moeed, mode" in bad.output
    missing = runner.invoke(app, ["resume", str(tmp_path / "absent")])
    assert missing.exit_code == 2 and "absent" in missing.output


def test_cli_resume_plot(reference, tmp_path):
    """`resume --plot` finishes an interrupted run and writes its front; into a missing folder it is
    refused before anything is resumed; on a complete run it only draws the figure."""
    out, _ = reference
    run = tmp_path / "run"
    with pytest.raises(_Stop):
        start_run(ZDT1, run, progress=_stop_after(10))
    before = _snapshot(run)
    missing = runner.invoke(app, ["resume", str(run), "--plot", str(tmp_path / "absent" / "front.png")])
    assert missing.exit_code == 2 and f"no directory {tmp_path / 'absent'}" in missing.output
    assert _snapshot(run) == before and not (tmp_path / "absent").exists()

    result = runner.invoke(app, ["resume", str(run), "--plot", str(run / "front.png")])
    assert result.exit_code == 0, result.output
    assert (run / "front.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (run / "pareto.csv").read_bytes() == (out / "pareto.csv").read_bytes()

    done = runner.invoke(app, ["resume", str(run), "--plot", str(tmp_path / "again.png")])
    assert done.exit_code == 0 and "already complete" in " ".join(done.output.split())  # rich wraps lines
    assert (tmp_path / "again.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_demo_writes_front(tmp_path):
    out = tmp_path / "demo"
    result = runner.invoke(app, ["demo", "--evaluations", "2000", "--out", str(out)])
    assert result.exit_code == 0, result.output
    for name in RUN_FILES + ("front.png",):
        assert (out / name).is_file(), name
    assert (out / "front.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    info = read_run_info(out)
    assert info["config"]["algorithm_options"] == {"eef": 0.54} and info["seed"] == 1
    again = runner.invoke(app, ["demo", "--evaluations", "2000", "--out", str(out)])
    assert again.exit_code == 2 and "--out" in again.output


def test_plot_front_writes_png(tmp_path, reference):
    import numpy as np

    from mechatron.experiments import load_front
    from mechatron.plotting import plot_front

    out, summary = reference
    F, names = load_front(out)
    assert F.shape == (summary.archive_size, 2) and names == ["f1", "f2"]
    fig = plot_front(F, path=tmp_path / "front.png", labels=names)
    assert (tmp_path / "front.png").stat().st_size > 5_000
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    fig = plot_front(np.array([[1e-3, 0.0], [1e-4, 1e-2], [1e-2, 1e-5]]))
    assert fig.axes[0].get_yscale() == "log" and "1 with a value <= 0 not shown" in \
        fig.axes[0].get_legend().get_texts()[0].get_text()
    assert plot_front(np.array([[0.0, 1.0]])).axes[0].get_xscale() == "linear"
    plot_front(np.empty((0, 2)), path=tmp_path / "empty.png")
    with pytest.raises(ValueError, match=r"\(n, 2\)"):
        plot_front(np.ones((3, 3)))


def test_an_error_between_generations_is_checkpointed(reference, tmp_path):
    out, _ = reference
    run = tmp_path / "run"

    def explode(row):
        if row["generation"] == 12:
            raise RuntimeError("progress callback failed")

    with pytest.raises(RuntimeError, match="progress callback failed"):
        start_run(ZDT1, run, progress=explode)
    info = read_run_info(run)
    assert info["status"] == "failed" and "progress callback failed" in info["error"]
    assert load_checkpoint(run / "checkpoint.npz")["state"].generation == 12
    resume_run(run)
    assert "error" not in read_run_info(run)
    assert (run / "pareto.csv").read_bytes() == (out / "pareto.csv").read_bytes()


def test_runner_imports_neither_cli_nor_plotting():
    code = ("import sys, mechatron.experiments; "
            "bad = [m for m in ('mechatron.cli', 'mechatron.plotting', 'matplotlib', 'typer', 'rich') "
            "if m in sys.modules]; print(bad); sys.exit(bool(bad))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_cli_says_when_a_run_ends_with_an_empty_archive(tmp_path):
    out = tmp_path / "empty"
    result = runner.invoke(app, ["optimize", "--evaluations", "200", "--seed", "3", "--out", str(out),
                                 "--pop-size", "20", "--second-pop-size", "40"])
    assert result.exit_code == 0, result.output
    assert read_run_info(out)["summary"]["archive_size"] == 0
    assert re.search(r"warning: the archive is empty: no feasible design was found in \d+ evaluations",
                     " ".join(result.output.split()))


def test_cli_spends_the_budget_asked_and_says_so(tmp_path):
    out = tmp_path / "budget"
    result = runner.invoke(app, ["optimize", "--evaluations", "2000", "--seed", "3", "--out", str(out),
                                 "--pop-size", "20", "--second-pop-size", "40", "--eef", "0.5"])
    assert result.exit_code == 0, result.output
    spent = read_run_info(out)["summary"]["evaluations"]
    assert 2000 <= spent < 2040
    assert f"{spent:,} (budget 2,000)" in result.output
    small = runner.invoke(app, ["optimize", "--evaluations", "50", "--seed", "3", "--out", str(tmp_path / "small")])
    assert small.exit_code == 2 and "evaluations must be >= 200" in small.output
    assert not (tmp_path / "small").exists()


def test_cli_refuses_a_used_directory_before_the_banner_and_names_no_internals(tmp_path):
    out = tmp_path / "used"
    args = ["optimize", "--problem", "pymoo:zdt1", "--evaluations", "600", "--seed", "1", "--out", str(out),
            "--pop-size", "10", "--second-pop-size", "20"]
    assert runner.invoke(app, args).exit_code == 0
    again = runner.invoke(app, args)
    assert again.exit_code == 2 and "already holds a run" in again.output
    assert "600 evaluations" not in again.output  # no banner before the error
    assert "(resume_run)" not in again.output and "(start_run)" not in again.output
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "(start_run)" not in runner.invoke(app, ["resume", str(empty)]).output
    bad_plot = runner.invoke(app, args[:-6] + ["--out", str(tmp_path / "new"), "--plot", str(tmp_path / "f.xyz")])
    assert bad_plot.exit_code == 2 and "valid extensions" in bad_plot.output and not (tmp_path / "new").exists()
    plotted = runner.invoke(app, args[:-6] + ["--out", str(tmp_path / "new"), "--plot", str(tmp_path / "f.png")])
    assert plotted.exit_code == 0 and (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"


def test_export_a_pareto_row_as_a_design_file_round_trip(tmp_path, moderate_design):
    import numpy as np

    from mechatron.experiments import runner as run_module
    from mechatron.io import evaluate_design, load_design
    from mechatron.problems import get_problem

    problem = get_problem("serial-parallel-3dof", variant="as-printed")
    X = np.stack([moderate_design, moderate_design * (1 + 1e-3 * np.arange(64) / 64)])
    F = problem.simulate(X).objectives
    out = tmp_path / "run"
    out.mkdir()
    config = RunConfig(problem="serial-parallel-3dof", problem_options={"variant": "as-printed"}, evaluations=200,
                       seed=1)
    (out / "run.json").write_text(json.dumps({"status": "complete", "config": config.to_dict(),
                                              "variable_names": problem.variable_names,
                                              "objective_names": problem.objective_names}))
    header, columns = run_module._pareto_table(problem, X, F)
    (out / "pareto.csv").write_bytes(run_module._csv_bytes(header, zip(*columns)))
    result = runner.invoke(app, ["export", str(out), "--row", "1", "--out", str(tmp_path / "d.json")])
    assert result.exit_code == 0, result.output
    design = load_design(tmp_path / "d.json")
    assert design["x"] == X[1].tolist() and design["variant"] == "as-printed" and "row 1" in design["note"]
    np.testing.assert_array_equal(evaluate_design(problem, design).objectives[0], F[1])
    bad = runner.invoke(app, ["export", str(out), "--row", "2", "--out", str(tmp_path / "e.json")])
    assert bad.exit_code == 2 and "row must be an integer in 0..1" in bad.output


def test_improved_preset_resumes_identically_and_the_cli_takes_it(tmp_path):
    """MOEED(preset="improved") through the runner: an interrupted run resumes bit-identically; the CLI's
    --preset reaches run.json, and an unknown preset is refused naming the valid ones."""
    config = replace(ZDT1, algorithm_options={"pop_size": 20, "second_pop_size": 40, "preset": "improved"})
    whole = tmp_path / "whole"
    start_run(config, whole)
    run = tmp_path / "interrupted"
    with pytest.raises(_Stop):
        start_run(config, run, progress=_stop_after(20))  # phase 1 (eef 0.9): the crowding selection's state
    resume_run(run)
    assert (run / "pareto.csv").read_bytes() == (whole / "pareto.csv").read_bytes()
    assert _history_without_time(run / "history.csv") == _history_without_time(whole / "history.csv")
    assert read_run_info(whole)["engine_config"]["phase1_selection"] == "crowding"

    out = tmp_path / "cli"
    result = runner.invoke(app, ["optimize", "--problem", "pymoo:zdt1", "--evaluations", "600", "--seed", "1",
                                 "--out", str(out), "--pop-size", "10", "--preset", "improved"])
    assert result.exit_code == 0, result.output
    assert read_run_info(out)["config"]["algorithm_options"] == {"pop_size": 10, "preset": "improved"}
    bad = runner.invoke(app, ["optimize", "--problem", "pymoo:zdt1", "--evaluations", "600", "--seed", "1",
                              "--out", str(tmp_path / "bad"), "--preset", "best"])
    assert bad.exit_code == 2 and "preset must be one of 'paper', 'improved'" in bad.output
    assert not (tmp_path / "bad").exists()


RETIRED_MESSAGE = (r"run {run} was recorded on kernel {kernel} of serial-parallel-3dof, retired in mechatron 0\.2\.0; "
                   r"`pip install mechatron==0\.1\.0` resumes it bit for bit, or pass --accept-kernel-change to "
                   r"continue it on kernel v3 \(results change at rounding level\)")


def _interrupted_3dof_run(tmp_path):
    """A short 3-DOF MOEED run stopped after 5 generations, and the same run left alone."""
    config = RunConfig(problem="serial-parallel-3dof", problem_options={"final_time": 1.0}, evaluations=600, seed=4,
                       algorithm_options={"pop_size": 20, "second_pop_size": 40})
    start_run(config, tmp_path / "whole")
    with pytest.raises(_Stop):
        start_run(config, tmp_path / "old", progress=_stop_after(5))
    return config, tmp_path / "old", tmp_path / "whole"


def test_a_run_on_a_retired_kernel_is_refused_on_resume_and_continues_when_accepted(tmp_path):
    """A 3-DOF run whose run.json predates the kernel field ran kernel v1, retired in 0.2.0: resume
    refuses it in one line naming the release that resumes it bit for bit and --accept-kernel-change,
    and changes nothing; accepted (API or CLI), it continues on v3, and run.json records the change
    (and the problem it now runs on), so a later resume goes on without the flag."""
    from mechatron.experiments.runner import RUN_JSON, KernelRetiredError
    from mechatron.io import write_json_atomic

    config, old, whole = _interrupted_3dof_run(tmp_path)
    info = read_run_info(old)
    assert info["problem"]["kernel"] == "v3" and info["versions"]["mechatron"] == __version__
    del info["problem"]["kernel"]  # as written before the field existed: kernel v1
    write_json_atomic(old / RUN_JSON, info)
    before = _snapshot(old)
    with pytest.raises(KernelRetiredError, match="^" + RETIRED_MESSAGE.format(run=re.escape(str(old)), kernel="v1") + "$"):
        resume_run(old)
    assert _snapshot(old) == before
    refused = runner.invoke(app, ["resume", str(old)])
    assert refused.exit_code == 2 and "--accept-kernel-change" in refused.output and "mechatron==0.1.0" in refused.output
    assert _snapshot(old) == before
    v2 = tmp_path / "v2"
    shutil.copytree(old, v2)
    write_json_atomic(v2 / RUN_JSON, {**info, "problem": {**info["problem"], "kernel": "v2"}})
    with pytest.raises(KernelRetiredError, match=RETIRED_MESSAGE.format(run=re.escape(str(v2)), kernel="v2")):
        resume_run(v2)

    accepted = runner.invoke(app, ["resume", str(old), "--accept-kernel-change"])
    assert accepted.exit_code == 0, accepted.output
    done = read_run_info(old)
    assert done["status"] == "complete" and done["problem"]["kernel"] == "v3"
    [change] = done["kernel_changes"]
    assert (change["session"], change["old"], change["new"], change["mechatron"]) == (2, "v1", "v3", __version__)
    assert change["date"] == done["timings"]["last_started"]
    assert (old / "pareto.csv").read_bytes() == (whole / "pareto.csv").read_bytes()  # it ran v3 all along here
    summary = resume_run(v2, accept_kernel_change=True)
    assert summary.status == "complete" and read_run_info(v2)["kernel_changes"][0]["old"] == "v2"


def test_an_accepted_kernel_change_is_remembered_and_checked(tmp_path):
    """After an accepted change a resume goes on without the flag (run.json's kernel_changes names the
    kernel); a malformed kernel_changes is refused naming run.json, nothing changed; a run whose options
    name a retired kernel is refused too, and built on the current kernel when accepted."""
    from mechatron.experiments.runner import RUN_JSON, KernelRetiredError, problem_as_recorded
    from mechatron.io import write_json_atomic

    config, old, whole = _interrupted_3dof_run(tmp_path)
    info = read_run_info(old)
    del info["problem"]["kernel"]
    later = {**info, "kernel_changes": [{"session": 2, "old": "v1", "new": "v3", "date": "2026-12-17T11:00:00+00:00"}]}
    bad = tmp_path / "bad"
    shutil.copytree(old, bad)
    write_json_atomic(bad / RUN_JSON, {**info, "kernel_changes": [{"old": "v1"}]})
    before = _snapshot(bad)
    with pytest.raises(CheckpointError, match=r"run\.json: 'kernel_changes' must be a non-empty list"):
        resume_run(bad, accept_kernel_change=True)
    assert _snapshot(bad) == before
    write_json_atomic(old / RUN_JSON, later)
    resume_run(old)  # accepted before: no flag needed
    assert (old / "pareto.csv").read_bytes() == (whole / "pareto.csv").read_bytes()
    assert len(read_run_info(old)["kernel_changes"]) == 1
    named = replace(config, problem_options={**config.problem_options, "kernel": "v1"})
    with pytest.raises(KernelRetiredError, match="kernel v1 of serial-parallel-3dof, retired in mechatron 0.2.0"):
        problem_as_recorded(named, read_run_info(whole))
    assert problem_as_recorded(named, read_run_info(whole), accept_kernel_change=True).kernel == "v3"
    assert problem_as_recorded(named, later).kernel == "v3"
    helped = runner.invoke(app, ["resume", "--help"], env={"COLUMNS": "200"})
    assert "--accept-kernel-change" in helped.output and "retired kernel" in helped.output


@pytest.mark.parametrize("preset", ["paper", "improved"])
def test_jde_adaptation_resumes_identically(tmp_path, preset):
    """adaptation="jde": each member's F and CR are part of the checkpointed state, so an interrupted run
    resumes bit-identically (in phase 1, where they are drawn and inherited)."""
    config = replace(ZDT1, algorithm_options={"pop_size": 20, "second_pop_size": 40, "preset": preset,
                                              "adaptation": "jde"})
    whole = tmp_path / "whole"
    start_run(config, whole)
    run = tmp_path / "interrupted"
    with pytest.raises(_Stop):
        start_run(config, run, progress=_stop_after(20))
    resume_run(run)
    assert (run / "pareto.csv").read_bytes() == (whole / "pareto.csv").read_bytes()
    assert _history_without_time(run / "history.csv") == _history_without_time(whole / "history.csv")


@pytest.mark.slow
def test_a_five_bar_run_recorded_before_index_samples_resumes_on_n(tmp_path, monkeypatch):
    """A five-bar run whose run.json predates ``index_samples`` summed the left Riemann sum; resumed,
    it continues on ``index_samples="n"`` (the problem it is evaluated on says so) and ends exactly as
    an uninterrupted "n" run; a run recorded with the option resumes on the recorded value; a recorded
    value out of range is refused, naming run.json, and nothing is changed."""
    from mechatron.experiments.runner import RUN_JSON, problem_as_recorded
    from mechatron.io import write_json_atomic
    from mechatron.problems.five_bar import FiveBar

    options = {"final_time": 0.1}
    config = RunConfig(problem="five-bar", algorithm="de", problem_options=options, evaluations=100, seed=3,
                       algorithm_options={"pop_size": 10})

    def final(run):
        best = json.loads((run / "best.json").read_text())
        return best["x"], best["F"], _history_without_time(run / "history.csv")

    start_run(replace(config, problem_options={**options, "index_samples": "n"}), tmp_path / "n")
    old = tmp_path / "old"
    monkeypatch.setattr(FiveBar.__init__, "__kwdefaults__",
                        {**FiveBar.__init__.__kwdefaults__, "index_samples": "n"})  # the code before the option
    with pytest.raises(_Stop):
        start_run(config, old, progress=_stop_after(4))
    monkeypatch.undo()
    info = read_run_info(old)
    assert info["problem"]["index_samples"] == "n"
    assert problem_as_recorded(config, info).index_samples == "n"  # recorded with the option: as recorded
    del info["problem"]["index_samples"]  # as written before the option existed
    write_json_atomic(old / RUN_JSON, info)
    assert problem_as_recorded(config, info).index_samples == "n"
    assert problem_as_recorded(config, {"problem": {**info["problem"], "index_samples": "paper"}}).index_samples \
        == "paper" == config.build_problem().index_samples
    bad = tmp_path / "bad"
    shutil.copytree(old, bad)
    write_json_atomic(bad / RUN_JSON, {**info, "problem": {**info["problem"], "index_samples": "n+1"}})
    before = _snapshot(bad)
    with pytest.raises(CheckpointError, match=r"run\.json.*index_samples must be one of"):
        resume_run(bad)
    assert _snapshot(bad) == before
    built = []
    original = FiveBar.__init__
    monkeypatch.setattr(FiveBar, "__init__", lambda self, *a, **k: (original(self, *a, **k),
                                                                     built.append(self.index_samples))[0])
    resume_run(old)
    monkeypatch.undo()
    assert built and built[-1] == "n"
    assert final(old) == final(tmp_path / "n")
    assert "index_samples" not in read_run_info(old)["problem"]


@pytest.mark.parametrize("problem", ["pymoo:zdt1", "pymoo:mw3"])
def test_improved_2_preset_resumes_identically(tmp_path, problem):
    """preset="improved-2": SHADE's memory and the epsilon level's start are part of the checkpointed state
    (statedata, no pickle), so a run interrupted in phase 1 resumes bit-identically, on an unconstrained and
    a constrained problem."""
    config = replace(ZDT1, problem=problem, algorithm_options={"pop_size": 20, "second_pop_size": 40,
                                                               "preset": "improved-2"})
    whole = tmp_path / "whole"
    start_run(config, whole)
    run = tmp_path / "interrupted"
    with pytest.raises(_Stop):
        start_run(config, run, progress=_stop_after(20))
    state = load_checkpoint(run / "checkpoint.npz")["state"]
    assert state.memory_F is not None and state.memory_F.shape == (5,) and state.epsilon_start is not None
    assert not np.all(state.memory_F == state.memory_F[0]) or state.memory_index != 0  # the memory was updated
    resume_run(run)
    assert (run / "pareto.csv").read_bytes() == (whole / "pareto.csv").read_bytes()
    assert _history_without_time(run / "history.csv") == _history_without_time(whole / "history.csv")
