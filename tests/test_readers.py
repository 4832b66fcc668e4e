"""Readers of run and design files (issue 17, points 8 and 10): a run directory or a design file may
come from anywhere, so every reader checks what it reads, and a damaged file gives one line naming
the file and the problem (exit code 1 or 2, no traceback) and changes nothing; no command writes over
a run's own files, nor over an existing file without --force.

The export cases use a hand-made serial-parallel-3dof run directory (run.json as the runner writes
it, no simulation); resume and compare use short MOEED runs on pymoo's ZDT1.
"""

import json
import os
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from mechatron.cli import app
from mechatron.experiments import RunConfig, start_run
from mechatron.experiments import runner as run_module

runner = CliRunner()
ZDT1 = RunConfig(problem="pymoo:zdt1", evaluations=3000, seed=1,
                 algorithm_options={"pop_size": 20, "second_pop_size": 40})


def _snapshot(directory):
    """Bytes of every file under ``directory`` (names included)."""
    return {p.relative_to(directory): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


def _one_line_error(result, *fragments):
    """The command failed cleanly: exit 1 or 2, no traceback, an error naming each fragment."""
    text = " ".join(result.output.split())
    assert result.exit_code in (1, 2), result.output
    assert isinstance(result.exception, SystemExit), repr(result.exception)  # not an uncaught exception
    assert "Traceback" not in result.output and "Error:" in text, result.output
    for fragment in fragments:
        assert fragment in text, (fragment, result.output)
    return text


# -- a completed serial-parallel-3dof run, written by hand (run.json as the runner writes it) ----------
@pytest.fixture(scope="module")
def sp_run(tmp_path_factory, moderate_design):
    from mechatron.problems import get_problem

    problem = get_problem("serial-parallel-3dof", variant="as-printed")
    config = RunConfig(problem="serial-parallel-3dof", problem_options={"variant": "as-printed"}, evaluations=200,
                       seed=1)
    X = np.stack([moderate_design * (1 + 1e-3 * k * np.arange(64) / 64) for k in range(3)])
    F = np.array([[1e-7, 0.3], [2e-7, 0.25], [4e-7, 0.21]])
    out = tmp_path_factory.mktemp("sp") / "run"
    out.mkdir()
    info = run_module._initial_info(config, config.engine_config(), problem)
    info.update(status="complete", summary={"generations": 1, "evaluations": 200, "failed_evaluations": 0,
                                            "archive_size": len(X), "elapsed_seconds": 1.0},
                files={"run": "run.json", "pareto": "pareto.csv"})
    (out / "run.json").write_text(json.dumps(info, indent=2))
    header, columns = run_module._pareto_table(problem, X, F)
    (out / "pareto.csv").write_bytes(run_module._csv_bytes(header, zip(*columns)))
    return out, X


def _edit_json(name, change):
    def mutate(run):
        data = json.loads((run / name).read_text())
        change(data)
        (run / name).write_text(json.dumps(data))
    return mutate


def _pareto_lines(change):
    def mutate(run):
        lines = (run / "pareto.csv").read_text().splitlines(keepends=True)
        (run / "pareto.csv").write_text("".join(change(lines)))
    return mutate


def _drop_column(name):
    def change(lines):
        header = lines[0].rstrip("\n").split(",")
        k = header.index(name)
        return [",".join(v for j, v in enumerate(line.rstrip("\n").split(",")) if j != k) + "\n" for line in lines]
    return change


EXPORT_CASES = {  # name: (change to the run directory, fragments of the message besides the file name)
    "empty pareto.csv": (lambda run: (run / "pareto.csv").write_bytes(b""), "pareto.csv", "is empty"),
    "no objective_names": (_edit_json("run.json", lambda info: info.pop("objective_names")), "run.json",
                           "names no objectives"),
    "header missing a variable": (_pareto_lines(_drop_column("a1")), "pareto.csv", "lacks the variable column(s) 'a1'"),
    "header missing an objective": (_pareto_lines(_drop_column("J2")), "pareto.csv", "objective column(s) 'J2'"),
    "short row": (_pareto_lines(lambda lines: lines[:2] + [lines[2].rsplit(",", 1)[0] + "\n"] + lines[3:]),
                  "pareto.csv", "line 3 has"),
    "truncated mid-row": (lambda run: (run / "pareto.csv").write_bytes((run / "pareto.csv").read_bytes()[:-400]),
                          "pareto.csv", "line 4 has"),
    "truncated at a line end": (_pareto_lines(lambda lines: lines[:-1]), "pareto.csv",
                                "has 2 rows but run.json records 3 archive members: the file and the run disagree"),
    "garbage bytes": (lambda run: (run / "pareto.csv").write_bytes(os.urandom(64) + b"\xff\xfe"), "pareto.csv",
                      "not UTF-8"),
    "NUL bytes": (lambda run: (run / "pareto.csv").write_bytes(b"a1,J1\x00\n1,2\n"), "pareto.csv",
                  "contains NUL bytes"),
    "a field over the csv limit": (_pareto_lines(lambda lines: lines[:1] + ['"' + "1" * 200_000 + '"' + lines[1][
        lines[1].index(","):]] + lines[2:]), "pareto.csv", "not a valid CSV file"),
    "a word for a number": (_pareto_lines(lambda lines: lines[:1] + ["abc" + lines[1][lines[1].index(","):]]
                                          + lines[2:]), "pareto.csv", "line 2, column 'a1': 'abc' is not a finite number"),
    "infinite variable": (_pareto_lines(lambda lines: lines[:1] + ["inf" + lines[1][lines[1].index(","):]]
                                        + lines[2:]), "pareto.csv", "'inf' is not a finite number"),
    "a column twice": (_pareto_lines(lambda lines: [lines[0].replace("a2,", "a1,", 1)] + lines[1:]), "pareto.csv",
                       "appears twice"),
    "pareto.csv missing": (lambda run: (run / "pareto.csv").unlink(), "pareto.csv", "is missing"),
    "pareto.csv a directory": (lambda run: ((run / "pareto.csv").unlink(), (run / "pareto.csv").mkdir()),
                               "pareto.csv", "is a directory"),
    "pareto.csv too large": (lambda run: os.truncate(run / "pareto.csv", run_module.MAX_TABLE_BYTES + 1),
                             "pareto.csv", "larger than"),
    "unfinished run": (_edit_json("run.json", lambda info: info.update(status="interrupted", summary=None)),
                       "is unfinished: it was interrupted", "mechatron resume"),
    "killed run": (_edit_json("run.json", lambda info: info.update(status="running")),
                   "is unfinished", "no process runs there", "mechatron resume"),
    "failed run": (_edit_json("run.json", lambda info: info.update(status="failed", error="MemoryError: x")),
                   "it failed (", "MemoryError", "mechatron resume"),
    "run.json garbage": (lambda run: (run / "run.json").write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00"), "run.json",
                         "not a UTF-8 text file"),
    "run.json deeply nested": (lambda run: (run / "run.json").write_text("[" * 100_000 + "]" * 100_000), "run.json",
                               "nested deeper than"),
    "run.json a list": (lambda run: (run / "run.json").write_text("[1, 2]"), "run.json", "does not describe a run"),
    "run.json too large": (lambda run: os.truncate(run / "run.json", run_module.MAX_RUN_JSON_BYTES + 1), "run.json",
                           "larger than"),
    "run.json repeated key": (lambda run: (run / "run.json").write_text(
        (run / "run.json").read_text().replace('"status": "complete"', '"status": "complete", "status": "running"')),
        "run.json", "appears twice"),
    "status unknown": (_edit_json("run.json", lambda info: info.update(status="done")), "run.json",
                       "'status' must be one of"),
    "archive_size a string": (_edit_json("run.json", lambda info: info["summary"].update(archive_size="3")),
                              "run.json", "'summary.archive_size' must be an integer"),
    "archive_size negative": (_edit_json("run.json", lambda info: info["summary"].update(archive_size=-1)),
                              "run.json", "'summary.archive_size' must be an integer >= 0"),
    "variable_names a string": (_edit_json("run.json", lambda info: info.update(variable_names="a1")), "run.json",
                                "'variable_names' must be a list of distinct strings"),
    "variable_names too few": (_edit_json("run.json", lambda info: info.update(variable_names=["a1", "a2"])),
                               "run.json", "'variable_names' must name the 64 variables"),
    "objective_names nested": (_edit_json("run.json", lambda info: info.update(objective_names=[["J1"], "J2"])),
                               "run.json", "'objective_names' must be"),
    "config a string": (_edit_json("run.json", lambda info: info.update(config="serial-parallel-3dof")), "run.json",
                        "does not describe a run"),
    "config evaluations 1e400": (lambda run: (run / "run.json").write_text(
        (run / "run.json").read_text().replace('"evaluations": 200,', '"evaluations": 1e400,', 1)),
        "run.json", "'config' is not a valid run configuration"),
    "config unknown problem": (_edit_json("run.json", lambda info: info["config"].update(problem="nope")),
                               "run.json", "unknown problem 'nope'"),
    "timings a string": (_edit_json("run.json", lambda info: info.update(timings="yesterday")), "run.json",
                         "'timings' must be an object"),
    "elapsed NaN": (_edit_json("run.json", lambda info: info["timings"].update(elapsed_seconds=float("nan"))),
                    "run.json", "'timings.elapsed_seconds' must be a finite number"),
    "files outside the run": (_edit_json("run.json", lambda info: info["files"].update(pareto="../../x.csv")),
                              "run.json", "'files.pareto' must be a file name in the run directory"),
}


@pytest.mark.parametrize("case", list(EXPORT_CASES))
def test_export_of_a_damaged_run_is_one_line_and_changes_nothing(sp_run, tmp_path, case):
    mutate, *fragments = EXPORT_CASES[case]
    run = tmp_path / "run"
    shutil.copytree(sp_run[0], run)
    mutate(run)
    before = _snapshot(tmp_path)
    result = runner.invoke(app, ["export", str(run), "--row", "0", "--out", str(tmp_path / "d.json")])
    text = _one_line_error(result, *fragments)
    assert str(run) in text  # the run (and the file) is named
    assert _snapshot(tmp_path) == before and not (tmp_path / "d.json").exists()


def test_export_of_an_intact_run_still_works_and_reads_every_row(sp_run, tmp_path):
    from mechatron.io import load_design

    run, X = sp_run
    for row in range(len(X)):
        result = runner.invoke(app, ["export", str(run), "--row", str(row), "--out", str(tmp_path / f"{row}.json")])
        assert result.exit_code == 0, result.output
        assert load_design(tmp_path / f"{row}.json")["x"] == X[row].tolist()


# -- point 8: never over a run's own files; an existing file only with --force ------------------------
@pytest.mark.parametrize("target", ["pareto.csv", "run.json", "checkpoint.pkl", "history.csv", ".lock",
                                    ".run.json.abc.tmp", "fronts.npz"])
@pytest.mark.parametrize("force", [False, True])
def test_export_never_writes_over_a_runs_own_file(sp_run, tmp_path, target, force):
    run = tmp_path / "run"
    shutil.copytree(sp_run[0], run)
    before = _snapshot(tmp_path)
    result = runner.invoke(app, ["export", str(run), "--row", "0", "--out", str(run / target)]
                           + (["--force"] if force else []))
    _one_line_error(result, "refusing to write", "never overwritten")
    assert _snapshot(tmp_path) == before


def test_export_resolves_symlinks_to_a_runs_files(sp_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(sp_run[0], run)
    (tmp_path / "link.json").symlink_to(run / "run.json")  # a file link
    (tmp_path / "dirlink").symlink_to(run, target_is_directory=True)  # a folder link: a new name in the run
    (tmp_path / "sub").mkdir()
    before = _snapshot(tmp_path)
    for out in (tmp_path / "link.json", tmp_path / "dirlink" / "pareto.csv",
                tmp_path / "sub" / ".." / "run" / "pareto.csv"):
        result = runner.invoke(app, ["export", str(run), "--row", "0", "--out", str(out), "--force"])
        _one_line_error(result, "refusing to write", "never overwritten", str(run))
        assert _snapshot(tmp_path) == before
    assert (tmp_path / "link.json").is_symlink()


def test_export_refuses_an_existing_file_unless_forced(sp_run, tmp_path):
    X = sp_run[1]
    run = tmp_path / "run"
    shutil.copytree(sp_run[0], run)
    target = tmp_path / "design.json"
    target.write_text("keep me")
    result = runner.invoke(app, ["export", str(run), "--row", "1", "--out", str(target)])
    _one_line_error(result, "design.json exists; give --force")
    assert target.read_text() == "keep me"
    forced = runner.invoke(app, ["export", str(run), "--row", "1", "--out", str(target), "--force"])
    assert forced.exit_code == 0, forced.output
    assert json.loads(target.read_text())["x"] == X[1].tolist()
    # a hard link to a run's file is refused even with --force (an in-place writer would change the run)
    os.link(run / "pareto.csv", tmp_path / "hard.json")
    before = (run / "pareto.csv").read_bytes()
    linked = runner.invoke(app, ["export", str(run), "--row", "1", "--out", str(tmp_path / "hard.json"), "--force"])
    _one_line_error(linked, "hard links")
    assert (run / "pareto.csv").read_bytes() == before
    folder = runner.invoke(app, ["export", str(run), "--row", "1", "--out", str(tmp_path)])
    _one_line_error(folder, "is a directory")


@pytest.mark.parametrize("option, name", [("--json", "run.json"), ("--json", "pareto.csv"), ("--plot", "front.png")])
def test_evaluate_outputs_follow_the_same_rule(sp_run, tmp_path, option, name):
    """evaluate --json/--plot: a run's file is refused (even with --force), an existing file without
    --force; both before any simulation."""
    run = tmp_path / "run"
    shutil.copytree(sp_run[0], run)
    (run / "front.png").write_bytes(b"\x89PNG old")
    before = _snapshot(tmp_path)
    args = ["evaluate", "serial-parallel-3dof", "--design", "tm", option, str(run / name)]
    if name == "front.png":  # not a run file, but it exists
        _one_line_error(runner.invoke(app, args), "front.png exists; give --force")
    else:
        _one_line_error(runner.invoke(app, args + ["--force"]), "never overwritten")
    assert _snapshot(tmp_path) == before
    same = runner.invoke(app, ["evaluate", "serial-parallel-3dof", "--design", "tm", "--json",
                               str(tmp_path / "a.png"), "--plot", str(tmp_path / "run" / ".." / "a.png")])
    _one_line_error(same, "name the same file")


def test_optimize_plot_refuses_an_existing_figure_before_the_run(tmp_path):
    (tmp_path / "front.png").write_bytes(b"old")
    args = ["optimize", "--problem", "pymoo:zdt1", "--evaluations", "600", "--seed", "1", "--out",
            str(tmp_path / "run"), "--pop-size", "10", "--second-pop-size", "20", "--plot", str(tmp_path / "front.png")]
    _one_line_error(runner.invoke(app, args), "front.png exists; give --force")
    assert not (tmp_path / "run").exists() and (tmp_path / "front.png").read_bytes() == b"old"
    forced = runner.invoke(app, args + ["--force"])
    assert forced.exit_code == 0, forced.output
    assert (tmp_path / "front.png").read_bytes()[:4] == b"\x89PNG"


# -- resume, plots and compare on real (short) runs --------------------------------------------------
@pytest.fixture(scope="module")
def zdt_runs(tmp_path_factory):
    """A complete and an interrupted ZDT1 run."""
    base = tmp_path_factory.mktemp("zdt")
    start_run(ZDT1, base / "complete")

    def stop(row):
        if row["generation"] >= 10:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        start_run(ZDT1, base / "interrupted", progress=stop)
    return base


RESUME_CASES = {
    "timings a string": (_edit_json("run.json", lambda info: info.update(timings="abc")), "'timings' must be an object"),
    "sessions 1e400": (lambda run: (run / "run.json").write_text(
        (run / "run.json").read_text().replace('"sessions": 1', '"sessions": 1e400')), "'timings.sessions'"),
    "seed a string": (_edit_json("run.json", lambda info: info["config"].update(seed="one")),
                      "seed must be a non-negative integer"),
    "config missing a field": (_edit_json("run.json", lambda info: info["config"].pop("evaluations")),
                               "'config' is not a valid run configuration"),
    "kernel a number": (_edit_json("run.json", lambda info: info["problem"].update(kernel=3)),
                        "'problem.kernel' must be a string"),
    "garbage": (lambda run: (run / "run.json").write_bytes(b"\xc3\x28\x00" * 10), "not a UTF-8 text file"),
    "deep": (lambda run: (run / "run.json").write_text('{"config": ' + "[" * 50 + "]" * 50 + "}"), "nested deeper"),
    "truncated": (lambda run: (run / "run.json").write_bytes((run / "run.json").read_bytes()[:200]), "invalid JSON"),
}


@pytest.mark.parametrize("which", ["interrupted", "complete"])
@pytest.mark.parametrize("case", list(RESUME_CASES))
def test_resume_with_a_damaged_run_json_is_one_line_and_changes_nothing(zdt_runs, tmp_path, which, case):
    mutate, fragment = RESUME_CASES[case]
    run = tmp_path / "run"
    shutil.copytree(zdt_runs / which, run)
    mutate(run)
    before = _snapshot(tmp_path)
    _one_line_error(runner.invoke(app, ["resume", str(run)]), str(run / "run.json"), fragment)
    assert _snapshot(tmp_path) == before


PLOT_CASES = {
    "empty pareto.csv": (lambda run: (run / "pareto.csv").write_bytes(b""), "is empty"),
    "a truncated pareto.csv": (_pareto_lines(lambda lines: lines[:-5]), "the file and the run disagree"),
    "a short row": (_pareto_lines(lambda lines: lines[:-1] + [lines[-1][: len(lines[-1]) // 2] + "\n"]), "values"),
}


@pytest.mark.parametrize("case", list(PLOT_CASES))
def test_resume_plot_of_a_complete_run_with_a_damaged_front(zdt_runs, tmp_path, case):
    mutate, fragment = PLOT_CASES[case]
    run = tmp_path / "run"
    shutil.copytree(zdt_runs / "complete", run)
    mutate(run)
    before = _snapshot(tmp_path)
    result = runner.invoke(app, ["resume", str(run), "--plot", str(tmp_path / "front.png")])
    _one_line_error(result, "no front figure", str(run / "pareto.csv"), fragment)
    assert _snapshot(tmp_path) == before


def test_resume_plot_refuses_an_existing_figure_before_resuming(zdt_runs, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(zdt_runs / "interrupted", run)
    (tmp_path / "front.png").write_bytes(b"old")
    before = _snapshot(tmp_path)
    _one_line_error(runner.invoke(app, ["resume", str(run), "--plot", str(tmp_path / "front.png")]),
                    "front.png exists; give --force")
    assert _snapshot(tmp_path) == before


COMPARE_CASES = {
    "history.csv garbage": ("history.csv", lambda p: p.write_bytes(b"generation,evaluations\n\x00\x01\x02\n"),
                            "history.csv"),
    "history.csv a word": ("history.csv", lambda p: p.write_text(p.read_text().replace("\n1,", "\nten,", 1)),
                           "history.csv: line 3, column 'generation': 'ten' is not a number"),
    "history.csv lost a column": ("history.csv", lambda p: p.write_text(
        "\n".join(line.split(",", 1)[1] for line in p.read_text().splitlines()) + "\n"),
        "lacks the column(s) generation"),
    "fronts.npz garbage": ("fronts.npz", lambda p: p.write_bytes(b"PK\x03\x04" + os.urandom(100)), "fronts.npz"),
    "fronts.npz of pickles": ("fronts.npz", lambda p: np.savez(p, evaluations=np.array([1], dtype=object),
                                                            F_0=np.zeros((1, 2))), "fronts.npz"),
    "fronts.npz wrong width": ("fronts.npz", lambda p: p.write_bytes(_npz(evaluations=np.array([5]),
                                                                         F_0=np.zeros((2, 3)))),
                               "'F_0' must be an (n, 2) float array"),
}


def _npz(**arrays):
    import io

    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "cmp"
    args = ["compare", "--problem", "pymoo:zdt1", "--algorithms", "moeed:pop_size=20:second_pop_size=40",
            "--seeds", "1", "--evaluations", "3000", "--out", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    return out, args


@pytest.mark.parametrize("case", list(COMPARE_CASES))
def test_compare_over_a_damaged_run_is_one_line_and_changes_nothing(compared, tmp_path, case):
    name, mutate, fragment = COMPARE_CASES[case]
    out = tmp_path / "cmp"
    shutil.copytree(compared[0], out)
    run = out / "moeed-pop_size=20-second_pop_size=40" / "seed-1"
    mutate(run / name)
    before = _snapshot(tmp_path)
    result = runner.invoke(app, [str(out) if a == str(compared[0]) else a for a in compared[1]])
    _one_line_error(result, str(run / name), fragment)
    assert _snapshot(tmp_path) == before


# -- design files ------------------------------------------------------------------------------------
def _x_file(last: str) -> str:
    return '{"problem": "serial-parallel-3dof", "x": [' + ", ".join(["0.1"] * 63 + [last]) + "]}"


DESIGN_CASES = {
    "1e400": (_x_file("1e400"), "'x'[63] must be finite, got inf"),
    "-1e400": (_x_file("-1e400"), "'x'[63] must be finite, got -inf"),
    "NaN": (_x_file("NaN"), "'x'[63] must be finite"),
    "Infinity": (_x_file("Infinity"), "'x'[63] must be finite"),
    "a 400-digit integer": (_x_file("9" * 400), "'x'[63] must be finite, got an integer of 400 digits"),
    "a 5000-digit integer": (_x_file("9" * 5000), "an integer of more than 4,300 digits"),
    "a string": (_x_file('"0.1"'), "'x'[63] must be a number, got '0.1'"),
    "a long string": (_x_file('"' + "a" * 10_000 + '"'), "'x'[63] must be a number"),
    "a nested list": (_x_file("[0.1]"), "'x'[63] must be a number, got [0.1]"),
    "deeply nested": ('{"x": ' + "[" * 100_000 + "]" * 100_000 + "}", "nested deeper than 32 levels"),
    "nested a little too deep": ('{"x": ' + "[" * 40 + "]" * 40 + "}", "nested deeper than 32 levels"),
    "garbage bytes": (b"\xff\xd8\xff\xe0 JFIF", "not a UTF-8 text file"),
    "a key twice": ('{"x": [1], "x": [2]}', "the key 'x' appears twice"),
    "truncated": (_x_file("0.1")[:100], "invalid JSON at line 1"),
    "a list": ("[0.1, 0.2]", "a design must be a JSON object, got list"),
    "too large": (None, "larger than 1,048,576 bytes"),
    "an unknown huge key": ('{"' + "k" * 5000 + '": 1, "x": [1]}', "unknown key(s)"),
}


@pytest.mark.parametrize("case", list(DESIGN_CASES))
def test_evaluate_a_corrupt_design_file_is_one_line(tmp_path, case):
    content, fragment = DESIGN_CASES[case]
    path = tmp_path / "design.json"
    if content is None:  # a 100 MB file (sparse): refused from its size, without reading it
        with open(path, "wb") as handle:
            handle.truncate(100 << 20)
    else:
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
    before = _snapshot(tmp_path)
    result = runner.invoke(app, ["evaluate", "serial-parallel-3dof", "--design", str(path)])
    text = _one_line_error(result, str(path), fragment)
    assert len(text) < 600  # the message quotes the input, cut short
    assert _snapshot(tmp_path) == before


def test_load_design_refuses_devices_and_pipes(tmp_path):
    from mechatron.io import load_design

    os.mkfifo(tmp_path / "pipe.json")
    for path in ("/dev/zero", tmp_path / "pipe.json"):  # would block or never end
        with pytest.raises(ValueError, match="not a regular file"):
            load_design(path)


# -- the library readers ---------------------------------------------------------------------------
def test_readers_return_checked_values(zdt_runs, sp_run):
    from mechatron.experiments import load_front, read_fronts, read_history, read_pareto, read_run_info

    run = zdt_runs / "complete"
    info = read_run_info(run)
    header, values = read_pareto(run)
    F, names = load_front(run)
    assert names == info["objective_names"] and F.shape == (info["summary"]["archive_size"], 2)
    np.testing.assert_array_equal(F, values[:, [header.index(n) for n in names]])
    history = read_history(run)
    assert [row["generation"] for row in history] == list(range(len(history)))
    assert all(isinstance(row["evaluations"], int) and isinstance(row["elapsed_seconds"], float) for row in history)
    evaluations, fronts = read_fronts(run, 2)
    assert evaluations[-1] == info["summary"]["evaluations"] and fronts[-1].shape == F.shape


def test_read_best_checks_a_hybrid_runs_best_design(tmp_path):
    from mechatron.experiments import RunFileError, read_best

    good = {"x": [0.1, 0.2], "F": [1.5], "status": "feasible", "found_by": "de", "violation_count": 0,
            "constraint_distance": 0.0, "sqp": None}
    (tmp_path / "best.json").write_text(json.dumps(good))
    assert read_best(tmp_path)["x"] == [0.1, 0.2]
    for change, fragment in (({"x": [0.1, None]}, "'x' must be a list of finite numbers"),
                             ({"x": [0.1, 10 ** 400]}, "'x' must be"),
                             ({"status": "great"}, "'status' must be one of"),
                             ({"F": "1.5"}, "'F' must be a list of numbers"),
                             ({"violation_count": -2}, "'violation_count' must be an integer >= 0"),
                             ({"sqp": {"iterations": "many"}}, "'sqp.iterations' must be an integer")):
        (tmp_path / "best.json").write_text(json.dumps({**good, **change}))
        with pytest.raises(RunFileError, match=fragment.replace("(", r"\(").replace("[", r"\[")):
            read_best(tmp_path)


def test_a_real_hybrid_runs_files_pass_the_checks(tmp_path):
    """best.json and history.csv as the runner writes them (DE, then SQP) read back through the checks."""
    from mechatron.experiments import read_best, read_history
    from mechatron.experiments.paper2 import _hybrid_history

    config = RunConfig(problem="pymoo:sphere", algorithm="hybrid", evaluations=200, seed=1,
                       algorithm_options={"pop_size": 10, "sqp_max_iter": 3})
    start_run(config, tmp_path / "run")
    best = read_best(tmp_path / "run")
    assert best["sqp"]["gradients"] == "finite differences" and best["status"] == "feasible"
    rows = _hybrid_history(tmp_path / "run")
    assert rows == read_history(tmp_path / "run") and rows[-1]["phase"] == "sqp"
    assert isinstance(rows[-1]["sqp_message"], str) and rows[0]["best_feasible"] in (True, False)
