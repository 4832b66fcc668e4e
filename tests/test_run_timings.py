"""run.json ``timings.evaluation_seconds`` (issue 20, point 3): the wall time inside the problem's
evaluations, summed over a run's sessions, recorded next to ``elapsed_seconds``, validated by the
run-info reader (and absent in older runs), and shown as the evaluator's share by the CLI.

The runs are short MOEED runs on pymoo's ZDT1 whose evaluation sleeps a known time per call, so the
evaluation time has a floor the test can check.
"""

import json
import shutil
import time

import pytest
from typer.testing import CliRunner

from mechatron.cli import app
from mechatron.experiments import RunConfig, RunFileError, read_run_info, resume_run, start_run
from mechatron.experiments import runner as run_module

ZDT1 = RunConfig(problem="pymoo:zdt1", evaluations=1000, seed=3, checkpoint_generations=5,
                 algorithm_options={"pop_size": 20, "second_pop_size": 40})
PAUSE = 0.01  # seconds each evaluation call sleeps


@pytest.fixture
def slow_zdt1(monkeypatch):
    """ZDT1 whose every ``_evaluate`` sleeps :data:`PAUSE` (results unchanged); the calls are counted."""
    from pymoo.problems.multi.zdt import ZDT1 as Zdt1

    calls = []
    original = Zdt1._evaluate

    def slow(self, *args, **kwargs):
        calls.append(1)
        time.sleep(PAUSE)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Zdt1, "_evaluate", slow)
    return calls


def test_a_run_records_its_evaluation_seconds(tmp_path, slow_zdt1):
    summary = start_run(ZDT1, tmp_path / "run")
    timings = read_run_info(tmp_path / "run")["timings"]
    floor = PAUSE * len(slow_zdt1)
    assert len(slow_zdt1) > 10
    assert floor <= timings["evaluation_seconds"] <= timings["elapsed_seconds"]
    assert summary.evaluation_seconds == timings["evaluation_seconds"]
    assert 0 < summary.evaluation_share <= 1
    # the timing wrappers are gone after the run: the problem is left as it was
    assert "evaluate" not in vars(ZDT1.build_problem())


def test_evaluation_seconds_are_summed_over_resumed_sessions(tmp_path, slow_zdt1):
    def stop(row):
        if row["generation"] >= 12:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        start_run(ZDT1, tmp_path / "run", progress=stop)
    first = len(slow_zdt1)
    interrupted = read_run_info(tmp_path / "run")["timings"]["evaluation_seconds"]
    assert interrupted >= PAUSE * first
    summary = resume_run(tmp_path / "run")
    second = len(slow_zdt1) - first
    timings = read_run_info(tmp_path / "run")["timings"]
    assert first > 0 and second > 0 and timings["sessions"] == 2
    assert PAUSE * (first + second) <= timings["evaluation_seconds"] <= timings["elapsed_seconds"]
    assert summary.evaluation_seconds == timings["evaluation_seconds"]
    # and the result is the one of a run left alone
    start_run(ZDT1, tmp_path / "alone")
    assert (tmp_path / "run" / "pareto.csv").read_bytes() == (tmp_path / "alone" / "pareto.csv").read_bytes()


@pytest.fixture(scope="module")
def complete_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("timings") / "run"
    start_run(ZDT1, out)
    return out


@pytest.mark.parametrize("value, fragment", [
    (-1.0, "a finite number >= 0"),
    ("3 s", "a finite number"),
    (float("nan"), "a finite number"),
    (True, "a finite number"),
    (1e9, "<= elapsed_seconds"),
])
def test_the_reader_refuses_a_bad_evaluation_seconds(complete_run, tmp_path, value, fragment):
    run = tmp_path / "run"
    shutil.copytree(complete_run, run)
    info = json.loads((run / "run.json").read_text())
    info["timings"]["evaluation_seconds"] = value
    (run / "run.json").write_text(json.dumps(info))
    before = (run / "run.json").read_bytes()
    with pytest.raises(RunFileError, match="'timings.evaluation_seconds' must be") as error:
        read_run_info(run)
    assert fragment in str(error.value) and str(run / "run.json") in str(error.value)
    assert "\n" not in str(error.value) and (run / "run.json").read_bytes() == before


def test_an_older_run_json_without_evaluation_seconds_is_read_and_resumed(complete_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(complete_run, run)
    info = json.loads((run / "run.json").read_text())
    del info["timings"]["evaluation_seconds"]
    (run / "run.json").write_text(json.dumps(info))
    assert "evaluation_seconds" not in read_run_info(run)["timings"]
    done = resume_run(run)
    assert done.already_complete and done.evaluation_seconds is None and done.evaluation_share is None


def test_the_cli_summary_shows_the_evaluators_share(tmp_path):
    result = CliRunner().invoke(app, ["optimize", "--problem", "pymoo:zdt1", "-n", "600", "--seed", "1",
                                      "--pop-size", "20", "--second-pop-size", "40", "--out", str(tmp_path / "r")],
                                env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    timings = read_run_info(tmp_path / "r")["timings"]
    share = 100 * timings["evaluation_seconds"] / timings["elapsed_seconds"]
    line = next(line for line in result.output.splitlines() if "evaluating" in line)
    assert f"{timings['evaluation_seconds']:,.1f} s ({share:.0f}% of the wall time)" in line


def test_a_checkpoint_keeps_the_evaluation_seconds(complete_run):
    data = run_module.load_checkpoint(complete_run / "checkpoint.npz")
    assert 0 < data["evaluation_seconds"] <= data["elapsed_seconds"]
