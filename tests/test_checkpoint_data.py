"""Issue 17, points 1, 9, 11 and 12: checkpoints are data, nothing in a run directory runs code,
resume never reruns a complete run, SIGTERM/SIGHUP stop a run like Ctrl-C, a full disk is named."""

import errno
import hashlib
import io
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mechatron.algorithms.pymoo_engine import (PYMOO_ALGORITHMS, PYMOO_PICKLE_GLOBALS, PymooConfig, PymooEngine,
                                               dump_algorithm, load_algorithm)
from mechatron.cli import app
from mechatron.experiments import (CheckpointError, RunConfig, RunError, RunWriteError, load_checkpoint,
                                   read_run_info, restart_overwrites, resume_run, start_run)
from mechatron.experiments import runner as runner_module
from mechatron.explore.runs import RunView
from mechatron.statedata import NUMPY_PICKLE_GLOBALS, DataError, data_file_bytes, read_data_file, restricted_loads

ZDT = RunConfig(problem="pymoo:zdt1", evaluations=600, seed=3, checkpoint_seconds=None, checkpoint_generations=3,
                algorithm_options={"pop_size": 20, "second_pop_size": 20})
NSGA2 = RunConfig(problem="pymoo:zdt2", algorithm="nsga2", evaluations=400, seed=4, checkpoint_seconds=None,
                  checkpoint_generations=3, algorithm_options={"pop_size": 20})
G1 = RunConfig(problem="pymoo:g1", algorithm="hybrid", evaluations=400, seed=1, checkpoint_seconds=None,
               checkpoint_generations=3, algorithm_options={"pop_size": 20, "sqp_max_iter": 5})
cli = CliRunner()


class _Stop(KeyboardInterrupt):
    pass


def _stop_after(generation):
    def progress(row):
        if row["generation"] >= generation:
            raise _Stop

    return progress


def _snapshot(directory):
    """Bytes and mtimes of every file (the lock aside: taking it is not a change)."""
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(directory.iterdir())
            if p.is_file() and p.name != ".lock"}


def _interrupted(config, out, generation=7):
    with pytest.raises(_Stop):
        start_run(config, out, progress=_stop_after(generation))
    return out


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """Uninterrupted runs: {name: directory}."""
    base = tmp_path_factory.mktemp("whole")
    out = {}
    for name, config in (("zdt", ZDT), ("nsga2", NSGA2), ("g1", G1)):
        start_run(config, base / name)
        out[name] = base / name
    return out


# -- malicious pickles ---------------------------------------------------------------------------
class _Payload:
    """Unpickling it calls ``function(*args)``, which would create ``marker``."""

    def __init__(self, function, args):
        self.function, self.args = function, args

    def __reduce__(self):
        return self.function, self.args


def _payloads(marker: Path) -> dict:
    import builtins
    import functools
    import importlib

    touch = f"open({str(marker)!r}, 'w').write('ran')"
    return {
        "os.system": _Payload(os.system, (f"touch {marker}",)),
        "builtins.eval": _Payload(builtins.eval, (touch,)),
        "subprocess.Popen": _Payload(subprocess.Popen, (["touch", str(marker)],)),
        "functools.partial": _Payload(functools.partial(os.system, f"touch {marker}"), ()),
        "importlib": _Payload(importlib.import_module, ("this",)),  # importing would run a module's code
    }


def test_malicious_payloads_are_refused_before_anything_runs(tmp_path, capsys):
    marker = tmp_path / "marker"
    for name, payload in _payloads(marker).items():
        data = pickle.dumps(payload)
        for load in (load_algorithm,
                     lambda d: restricted_loads(d, PYMOO_PICKLE_GLOBALS | NUMPY_PICKLE_GLOBALS),
                     lambda d: restricted_loads(d, runner_module._LEGACY_GLOBALS)):
            with pytest.raises(pickle.UnpicklingError, match="is not an allowed class or function"):
                load(data)
        assert not marker.exists(), name
    assert "Zen of Python" not in capsys.readouterr().out  # `import this` never ran either


def _legacy_bytes(payload) -> bytes:
    """A version-1 checkpoint.pkl envelope around ``payload`` (any object), its digest correct."""
    inner = pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
    return pickle.dumps({"format": "mechatron.run-checkpoint", "version": 1,
                         "sha256": hashlib.sha256(inner).hexdigest(), "payload": inner})


def _npz_with_object_array(payload) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, X=np.array([payload, 1], dtype=object), F=np.zeros((0, 2)))
    return buffer.getvalue()


def test_a_crafted_checkpoint_in_any_file_resume_or_explore_reads_runs_nothing(tmp_path):
    """The os.system payload as the old checkpoint.pkl (digest recomputed, as an attacker would), as
    checkpoint.npz (raw, as an object array, and as valid data whose pymoo algorithm is the payload),
    and as every other file: resume and the explorer refuse or ignore it; the marker never appears."""
    marker = tmp_path / "marker"
    evil = _Payload(os.system, (f"touch {marker}",))
    base = _interrupted(NSGA2, tmp_path / "base", 5)
    config = read_run_info(base)["config"]
    data_file = data_file_bytes({"config": config, "engine": "pymoo", "history": [], "elapsed_seconds": 0.0,
                                 "mechatron_version": "x", "fronts": [],
                                 "state": {"algorithm_pickle": np.frombuffer(pickle.dumps(evil), dtype=np.uint8),
                                           "generation": 1, "n_evaluations": 20, "n_failed": 0, "n_feasible": 0,
                                           "archive": None}},
                                runner_module.CHECKPOINT_FORMAT, runner_module.CHECKPOINT_VERSION)
    cases = {
        "checkpoint.pkl": _legacy_bytes({"config": config, "state": evil, "history": []}),
        "checkpoint.npz": pickle.dumps(evil),
        "front_live.npz": pickle.dumps(evil),
        "run.json": pickle.dumps(evil), "history.csv": pickle.dumps(evil), "pareto.csv": pickle.dumps(evil),
        "fronts.npz": pickle.dumps(evil),
    }
    cases_npz = {"checkpoint.npz": [_npz_with_object_array(evil), data_file],
                 "front_live.npz": [_npz_with_object_array(evil)], "fronts.npz": [_npz_with_object_array(evil)]}
    k = 0
    for name, contents in [(n, c) for n, c in cases.items()] + [(n, c) for n, cs in cases_npz.items() for c in cs]:
        run = tmp_path / f"case{k}"
        k += 1
        shutil.copytree(base, run)
        if name == "checkpoint.pkl":
            (run / "checkpoint.npz").unlink()  # so that resume reads the old format
        (run / name).write_bytes(contents)
        before = _snapshot(run)
        try:
            resume_run(run)
        except (RunError, ValueError):
            pass  # refused: fine; only running the payload would not be
        if name in ("checkpoint.pkl", "checkpoint.npz"):
            assert _snapshot(run) == before, name  # refused, nothing changed
        view = RunView(run)
        view.refresh()
        assert not marker.exists(), (name, contents[:40])
        assert isinstance(view.message, str)


def test_the_explorer_reads_a_live_front_from_front_live_npz_never_the_checkpoint(tmp_path, monkeypatch):
    run = _interrupted(ZDT, tmp_path / "run")
    archive = load_checkpoint(run / "checkpoint.npz")["state"].archive

    def never(*args, **kwargs):
        raise AssertionError("the explorer unpickled or read a checkpoint")

    for name in ("load_checkpoint", "_load_legacy_checkpoint", "restricted_loads"):
        monkeypatch.setattr(runner_module, name, never)
    monkeypatch.setattr(pickle, "loads", never)
    (run / "checkpoint.npz").unlink()
    view = RunView(run)
    assert view.source == "checkpoint (generation 7, live)" and view.message == ""
    assert len(archive.F) > 0 and np.array_equal(view.F, archive.F) and np.array_equal(view.X, archive.X)


# -- the format ----------------------------------------------------------------------------------
def test_checkpoint_is_data_read_without_pickle(tmp_path):
    run = _interrupted(ZDT, tmp_path / "run")
    assert not (run / "checkpoint.pkl").exists()
    with np.load(run / "checkpoint.npz", allow_pickle=False) as data:
        members = {k: data[k] for k in data.files}
    assert all(not a.dtype.hasobject for a in members.values())
    tree = json.loads(members["tree"].tobytes())
    assert tree["engine"] == "moeed" and tree["state"]["rng"]["$generator"]["bit_generator"] == "PCG64"
    saved = load_checkpoint(run / "checkpoint.npz")
    assert saved["state"].generation == 7 and len(saved["history"]) == 8
    with np.load(run / "front_live.npz", allow_pickle=False) as live:  # the front at that checkpoint
        assert int(live["generation"]) == 7 and int(live["n_evaluations"]) == saved["state"].n_evaluations
        assert np.array_equal(live["F"], saved["state"].archive.F) and len(live["F"]) > 0
        assert live["X"].shape == (len(live["F"]), 30) and bool(live["archive"])


def test_the_history_is_encoded_once_and_written_as_if_encoded_whole(tmp_path):
    """Each checkpoint's history.csv and checkpoint.npz are the bytes of encoding the whole history
    again (runfiles._csv_bytes, the tree's own encoding), while the encoder keeps every row's
    encoding: a history that grows by a generation at a time, gains a column, holds a numpy scalar
    (not a plain record: the tree's encoding takes over) and None cells; and a real run's files."""
    from mechatron.experiments.checkpoints import _checkpoint_bytes
    from mechatron.experiments.config import CHECKPOINT_FORMAT
    from mechatron.experiments.historyfiles import HistoryEncoder
    from mechatron.experiments.runfiles import _csv_bytes

    def whole_csv(history):
        columns = []
        for row in history:
            columns.extend(k for k in row if k not in columns and k != "elapsed_seconds")
        columns.append("elapsed_seconds")
        return _csv_bytes(columns, ([row.get(k) for k in columns] for row in history))

    run = _interrupted(ZDT, tmp_path / "run")  # a run checkpointed every 3 generations
    saved = load_checkpoint(run / "checkpoint.npz")
    assert (run / "history.csv").read_bytes() == whole_csv(saved["history"]) and len(saved["history"]) == 8
    state, encoder, history = saved["state"], HistoryEncoder(), []
    rows = [{"generation": g, "n_evaluations": 100 * g, "phase": 1 + (g > 3), "hv": 0.1 * g, "note": None,
             "elapsed_seconds": 0.5 * g} for g in range(6)]
    rows[4]["archive_size"] = 17  # a column appears late: the lines are redone
    rows[5]["spread"] = np.float64(0.25)  # not a plain value: the tree encodes this history itself
    for k, row in enumerate(rows):
        history.append(row)
        assert encoder.csv_bytes(history) == whole_csv(history)
        text = encoder.json_text(history)
        assert (text is None) == (k >= 5)
        if text is not None:
            assert text == json.dumps(history, allow_nan=False, separators=(",", ":"))
        kept = _checkpoint_bytes(ZDT, state, history, 1.5, [], 0.5, history_json=text)
        again = _checkpoint_bytes(ZDT, state, history, 1.5, [], 0.5)
        assert read_data_file(kept, CHECKPOINT_FORMAT, 2)["history"] == history
        with zipfile.ZipFile(io.BytesIO(kept)) as a, zipfile.ZipFile(io.BytesIO(again)) as b:
            assert a.namelist() == b.namelist() and "tree.npy" in a.namelist()
            assert all(a.read(name) == b.read(name) for name in a.namelist())  # byte for byte, digest included


def test_a_tampered_tree_is_refused_naming_the_field(tmp_path):
    run = _interrupted(ZDT, tmp_path / "run")
    tree = read_data_file((run / "checkpoint.npz").read_bytes(), runner_module.CHECKPOINT_FORMAT, 2)
    tree["state"]["X"] = np.zeros((20, 7))  # wrong width: the digest is recomputed, as a forger would
    (run / "checkpoint.npz").write_bytes(data_file_bytes(tree, runner_module.CHECKPOINT_FORMAT, 2))
    before = _snapshot(run)
    with pytest.raises(CheckpointError, match=r"checkpoint.npz is malformed \(state.X: expected shape \(n, 30\)"):
        resume_run(run)
    assert _snapshot(run) == before
    from mechatron.statedata import decode

    with pytest.raises(DataError, match="state.rng: the generator's bit_generator must be one of PCG64"):
        decode({"rng": {"$generator": {"bit_generator": "os.system", "state": {}}}}, {})
    with pytest.raises(DataError, match=r"state.X: refers to a missing array 'a9'"):
        decode({"X": {"$array": "a9"}}, {})


def test_an_npz_member_declaring_more_data_than_it_holds_is_refused():
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                      "shape": (10 ** 12,)})
        archive.writestr("X.npy", header.getvalue() + bytes(16))  # the header writes the magic string too
    with pytest.raises(DataError, match="declares 8000000000000 bytes of data, holds 16"):
        runner_module.load_npz(buffer.getvalue())


def test_pymoo_pickle_globals_cover_the_five_engines():
    """What every pymoo engine pickles after a few generations is in the committed allow-list, and reads
    back into an algorithm that goes on exactly as the original."""
    from pymoo.problems import get_problem

    seen = set()

    class Recorder(pickle.Unpickler):
        def find_class(self, module, name):
            seen.add(f"{module}.{name}")
            return super().find_class(module, name)

    for name in PYMOO_ALGORITHMS:
        problem = get_problem("zdt3")
        engine = PymooEngine(PymooConfig(name, {"pop_size": 12}, 200))
        state = engine.start(problem, 5)
        for _ in range(3):
            engine.step(state, problem)
        data = dump_algorithm(state.algorithm)
        Recorder(io.BytesIO(data)).load()
        copy = load_algorithm(data)
        for key in ("X", "F", "CV"):
            assert np.array_equal(copy.pop.get(key), state.algorithm.pop.get(key)), (name, key)
        assert copy.random_state.bit_generator.state == state.algorithm.random_state.bit_generator.state
        if name != "spea2":  # pymoo's SPEA2 is not deterministic for a seed (see below)
            twin = replace(state, algorithm=copy)
            engine.step(state, problem)
            engine.step(twin, problem)
            assert np.array_equal(state.archive.F, twin.archive.F), name
    assert seen <= PYMOO_PICKLE_GLOBALS | NUMPY_PICKLE_GLOBALS, sorted(seen - PYMOO_PICKLE_GLOBALS - NUMPY_PICKLE_GLOBALS)


@pytest.mark.parametrize("algorithm", ["smsemoa", "agemoea"])
def test_other_pymoo_runs_resume_identically(tmp_path, algorithm):
    """SMS-EMOA's tournament is a decorated function that plain pickle cannot write: its checkpoints failed.
    (SPEA2 is left out: pymoo 0.6.2's SPEA2 gives different fronts for one seed even uninterrupted.)"""
    config = replace(NSGA2, algorithm=algorithm)
    start_run(config, tmp_path / "whole")
    _interrupted(config, tmp_path / "cut", 5)
    resume_run(tmp_path / "cut")
    assert (tmp_path / "whole" / "pareto.csv").read_bytes() == (tmp_path / "cut" / "pareto.csv").read_bytes()


# -- old runs ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("name, config", [("zdt", ZDT), ("nsga2", NSGA2), ("g1", G1)])
def test_an_old_checkpoint_pkl_resumes_identically_and_is_replaced(whole, tmp_path, name, config):
    """A version-1 checkpoint.pkl, crafted as mechatron wrote it (a pickle of the state objects in a digest
    envelope), resumes with the uninterrupted run's results; the first checkpoint replaces it by data."""
    run = _interrupted(config, tmp_path / "run", 4)
    data = load_checkpoint(run / "checkpoint.npz")
    old = {k: data[k] for k in ("config", "state", "history", "elapsed_seconds", "mechatron_version", "fronts")}
    (run / "checkpoint.pkl").write_bytes(_legacy_bytes(old))
    (run / "checkpoint.npz").unlink()
    assert load_checkpoint(run / "checkpoint.pkl")["state"].generation == data["state"].generation
    resume_run(run)
    assert (run / "pareto.csv").read_bytes() == (whole[name] / "pareto.csv").read_bytes()
    assert not (run / "checkpoint.pkl").exists() and (run / "checkpoint.npz").exists()


# -- point 9: resume without a checkpoint ----------------------------------------------------------
def test_resume_of_a_complete_run_whose_checkpoint_is_gone_changes_nothing(whole, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(whole["zdt"], run)
    (run / "checkpoint.npz").unlink()
    before = _snapshot(run)
    summary = resume_run(run)
    assert summary.already_complete and summary.status == "complete"
    assert _snapshot(run) == before
    summary = resume_run(run, restart=True)  # a complete run is never restarted
    assert summary.already_complete and _snapshot(run) == before
    result = cli.invoke(app, ["resume", str(run), "--restart"])
    assert result.exit_code == 0 and "already complete" in result.output and _snapshot(run) == before
    (run / "pareto.csv").unlink()
    before = _snapshot(run)
    with pytest.raises(RunError, match="is complete, but pareto.csv is missing; nothing was changed"):
        resume_run(run)
    assert _snapshot(run) == before


def test_resume_of_an_incomplete_run_without_its_checkpoint_is_refused_with_the_way_out(whole, tmp_path):
    run = _interrupted(ZDT, tmp_path / "run")
    (run / "checkpoint.npz").unlink()
    before = _snapshot(run)
    with pytest.raises(RunError, match=r"is interrupted and its checkpoint checkpoint.npz is missing.*nothing was "
                                       r"changed.*--restart` starts it again from zero.*overwrites front_live.npz, "
                                       r"history.csv"):
        resume_run(run)
    assert _snapshot(run) == before
    result = cli.invoke(app, ["resume", str(run)], terminal_width=400)
    assert result.exit_code == 2 and f"mechatron resume {run} --restart" in result.output.replace("\n", "")
    assert _snapshot(run) == before
    assert restart_overwrites(run) == ["front_live.npz", "history.csv"]
    result = cli.invoke(app, ["resume", str(run), "--restart"], terminal_width=400)
    assert result.exit_code == 0, result.output
    assert "removes front_live.npz, history.csv" in result.output.replace("\n", "")
    assert (run / "pareto.csv").read_bytes() == (whole["zdt"] / "pareto.csv").read_bytes()
    assert read_run_info(run)["status"] == "complete"


# -- point 12: disk full ---------------------------------------------------------------------------
@pytest.mark.parametrize("target, nth", [("checkpoint.npz", 2), ("pareto.csv", 1)])
def test_disk_full_names_the_file_and_the_way_out(whole, tmp_path, monkeypatch, target, nth):
    """From its nth write on, ``target`` cannot be written (the disk stays full; smaller files still fit)."""
    real, calls = runner_module.write_bytes_atomic, []

    def full(path, data):
        if Path(path).name == target:
            calls.append(path)
            if len(calls) >= nth:
                raise OSError(errno.ENOSPC, "No space left on device")
        real(path, data)

    monkeypatch.setattr(runner_module, "write_bytes_atomic", full)
    run = tmp_path / "run"
    with pytest.raises(RunWriteError) as error:
        start_run(ZDT, run)
    message = str(error.value)
    assert f"cannot write {run / target}: the disk is full" in message and "\n" not in message
    assert f"free some space, then `mechatron resume {run}`" in message
    info = read_run_info(run)
    assert info["status"] == "failed" and str(run / target) in info["error"]
    monkeypatch.setattr(runner_module, "write_bytes_atomic", real)
    resume_run(run)
    assert (run / "pareto.csv").read_bytes() == (whole["zdt"] / "pareto.csv").read_bytes()


def test_disk_full_on_the_command_line_is_one_line(tmp_path, monkeypatch):
    real = runner_module.write_bytes_atomic

    def full(path, data):
        if Path(path).name == "checkpoint.npz":
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, data)

    monkeypatch.setattr(runner_module, "write_bytes_atomic", full)
    run = tmp_path / "run"
    result = cli.invoke(app, ["optimize", "--problem", "pymoo:zdt1", "--evaluations", "600", "--seed", "1",
                              "--pop-size", "20", "--checkpoint-generations", "3", "--out", str(run)],
                        terminal_width=400)
    assert result.exit_code == 1
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert "Traceback" not in result.output and any(
        f"cannot write {run / 'checkpoint.npz'}: the disk is full" in line and "mechatron resume" in line
        for line in lines)
    assert read_run_info(run)["status"] == "failed"


# -- point 11: SIGTERM and SIGHUP ------------------------------------------------------------------
@pytest.mark.parametrize("command, signum", [("optimize", signal.SIGTERM), ("optimize", signal.SIGHUP),
                                             ("compare", signal.SIGTERM)])
def test_sigterm_and_sighup_stop_a_run_like_ctrl_c(tmp_path, command, signum):
    """A long run (only a final checkpoint is ever due) is sent the signal once it is under way: it
    writes that checkpoint, run.json says interrupted, the way to continue is printed."""
    out = tmp_path / "out"
    if command == "optimize":
        args, run, hint = ["optimize", "--pop-size", "20", "--checkpoint-seconds", "3600", "--seed", "1"], out, \
            f"continue with: mechatron resume {out}"
    else:  # compare checkpoints every 60 s: the run is stopped well before
        args, run, hint = ["compare", "--algorithms", "moeed:pop_size=20", "--seeds", "1"], \
            out / "moeed-pop_size=20" / "seed-1", "continue with the same command"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p), "COLUMNS": "400"}
    process = subprocess.Popen([sys.executable, "-m", "mechatron.cli", *args, "--problem", "pymoo:zdt1",
                                "--evaluations", "2000000", "--out", str(out)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and not (run / "run.json").exists():
            time.sleep(0.2)
        time.sleep(3)  # some generations
        assert process.poll() is None and not (run / "checkpoint.npz").exists()
        process.send_signal(signum)
        _, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 128 + signum, err
    assert hint in err.replace("\n", "")
    assert read_run_info(run)["status"] == "interrupted"
    saved = load_checkpoint(run / "checkpoint.npz")
    assert saved["state"].generation > 0 and len(saved["history"]) == saved["state"].generation + 1
