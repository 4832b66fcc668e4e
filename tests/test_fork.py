"""Forks (mechatron.experiments.fork): a run continued from another run's kept checkpoint is the run
its configuration gives from the start, bit for bit; bad forks are refused with nothing written."""

import json
import shutil

import pytest

from mechatron.experiments import RunConfig, read_history, start_run
from mechatron.experiments.config import CheckpointError, RunError, RunExistsError
from mechatron.experiments.fork import fork_run, kept_checkpoint
from mechatron.experiments.runner import resume_run

NP = 8


def _config(algorithm, generations, seed=1, **options):
    opts = {"pop_size": NP, **({"sqp_max_iter": 5} if algorithm == "hybrid" else {}), **options}
    return RunConfig(problem="five-bar", algorithm=algorithm, algorithm_options=opts,
                     evaluations=NP * (generations + 1), seed=seed, checkpoint_seconds=None)


def _same_run(a, b):
    """best.json, history (but for its wall times) and the summary's counts agree."""
    assert json.loads((a / "best.json").read_text()) == json.loads((b / "best.json").read_text())
    strip = lambda rows: [{k: v for k, v in r.items() if k != "elapsed_seconds"} for r in rows]
    assert strip(read_history(a)) == strip(read_history(b))
    sa, sb = (json.loads((d / "run.json").read_text())["summary"] for d in (a, b))
    assert {k: sa[k] for k in ("generations", "evaluations", "failed_evaluations")} == \
        {k: sb[k] for k in ("generations", "evaluations", "failed_evaluations")}


@pytest.fixture(scope="module")
def trunk(tmp_path_factory):
    out = tmp_path_factory.mktemp("fork") / "trunk"
    start_run(_config("de", 4), out, keep_checkpoints_at=(2, 3))
    return out


def test_kept_checkpoints_and_forks_equal_fresh_runs(trunk, tmp_path):
    assert kept_checkpoint(trunk, 2).is_file() and kept_checkpoint(trunk, 3).is_file()
    assert not kept_checkpoint(trunk, 4).exists() and not kept_checkpoint(trunk, 1).exists()
    # the hybrid at G_max 2: the SQP from generation 2's population
    fork_run(trunk, 2, _config("hybrid", 2), tmp_path / "fork_h2")
    start_run(_config("hybrid", 2), tmp_path / "fresh_h2")
    _same_run(tmp_path / "fork_h2", tmp_path / "fresh_h2")
    info = json.loads((tmp_path / "fork_h2" / "run.json").read_text())
    assert info["forked_from"]["generation"] == 2 and info["forked_from"]["config"]["algorithm"] == "de"
    assert info["status"] == "complete" and info["timings"]["elapsed_seconds"] > 0
    # DE alone beyond the trunk's end, forked at 3
    fork_run(trunk, 3, _config("de", 6), tmp_path / "fork_d6")
    start_run(_config("de", 6), tmp_path / "fresh_d6")
    _same_run(tmp_path / "fork_d6", tmp_path / "fresh_d6")


def test_a_killed_fork_resumes_to_the_same_run(trunk, tmp_path):
    out = tmp_path / "fork"
    fork_run(trunk, 3, _config("de", 5), out)
    reference = (out / "best.json").read_text()
    # back to the fork's first checkpoint: what fork_run left before running
    shutil.rmtree(out)
    fork = tmp_path / "again"
    from mechatron.experiments import fork as fork_module

    calls = []
    real = fork_module._Driver.run

    def interrupt(self):
        calls.append(1)
        raise KeyboardInterrupt

    fork_module._Driver.run = interrupt
    try:
        with pytest.raises(KeyboardInterrupt):
            fork_run(trunk, 3, _config("de", 5), fork)
    finally:
        fork_module._Driver.run = real
    assert calls and (fork / "checkpoint.npz").exists()
    resume_run(fork)
    assert (fork / "best.json").read_text() == reference


def test_bad_forks_are_refused_and_write_nothing(trunk, tmp_path):
    with pytest.raises(RunError, match="kept no checkpoint at generation 1"):
        fork_run(trunk, 1, _config("hybrid", 1), tmp_path / "a")
    with pytest.raises(ValueError, match="seed differ"):
        fork_run(trunk, 2, _config("hybrid", 2, seed=2), tmp_path / "b")
    with pytest.raises(ValueError, match="moeed"):
        fork_run(trunk, 2, RunConfig(problem="five-bar", algorithm="moeed", evaluations=400, seed=1), tmp_path / "c")
    # a kept file whose state is not at the generation its name says
    shutil.copy(kept_checkpoint(trunk, 3), kept_checkpoint(trunk, 1))
    try:
        with pytest.raises(CheckpointError, match="holds generation 3, not 1"):
            fork_run(trunk, 1, _config("hybrid", 1), tmp_path / "d")
    finally:
        kept_checkpoint(trunk, 1).unlink()
    assert not any((tmp_path / n).exists() for n in "abcd")
    with pytest.raises(RunExistsError):
        fork_run(trunk, 2, _config("hybrid", 2), trunk)
