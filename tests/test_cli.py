"""The command line (typer CliRunner, in-process) and design-file validation (mechatron.io).

The kernel compiles once per test session (about 10 s); every simulation here is a
single design or a tiny batch.
"""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from mechatron import __version__
from mechatron.cli import app
from mechatron.io import (
    DESIGN_KEYS,
    evaluate_design,
    example_design_path,
    load_design,
    replicate_design,
    result_summary,
    save_design,
    write_json_atomic,
)

runner = CliRunner()
PROBLEM = "serial-parallel-3dof"


def _write(path, obj):
    path.write_text(json.dumps(obj))
    return path


@pytest.fixture(scope="module")
def tm():
    return load_design(example_design_path("tm"))


# -- mechatron.io -------------------------------------------------------------------
def test_examples_load_in_physical_form():
    for name in ("tm", "sm"):
        design = load_design(example_design_path(name))
        assert design["problem"] == PROBLEM
        assert set(design["parameters"]) == {"mass", "com_distance", "com_angle", "inertia", "length"}
        assert all(len(v) == 5 for v in design["parameters"].values())
        assert len(design["gains"]) == 9
        assert "Table 6" in design["note"]
    tm = load_design(example_design_path("tm"))
    assert tm["parameters"]["mass"][0] == 4.3842 and tm["gains"][0] == 12589.11
    assert tm["parameters"]["length"] == [0.21, 0.25, 0.21, 0.259, 0.204]
    with pytest.raises(ValueError, match="tm, sm"):
        example_design_path("xx")


def test_x_of_wrong_length_names_file_field_and_length(tmp_path):
    path = _write(tmp_path / "design.json", {"problem": PROBLEM, "variant": "corrected", "x": [0.1] * 63})
    with pytest.raises(ValueError, match=r"design\.json: 'x' must have 64 values, got 63"):
        load_design(path)


@pytest.mark.parametrize("design, message", [
    ({"problem": PROBLEM, "x": [0.1] * 64, "colour": "red"}, r"unknown key.*'colour'.*valid keys: problem, variant, x"),
    ({"problem": PROBLEM}, r"give 'x' .* or 'parameters' \+ 'gains'"),
    ({"problem": "nope", "x": [0.1] * 64}, r"unknown problem 'nope'; valid names: .*serial-parallel-3dof"),
    ({"x": [0.1] * 63 + ["a"]}, r"'x'\[63\] must be a number"),
    ({"x": [0.1] * 63 + [True]}, r"'x'\[63\] must be a number"),
    ({"x": "0.1"}, r"'x' must be a list of 64 numbers"),
    ({"parameters": {}, "gains": [1] * 9}, r"'parameters' must have exactly the keys .*missing mass"),
    ({"parameters": {"mass": [1] * 5}}, r"'gains' is missing"),
    ({"x": [0.1] * 64, "gains": [1] * 9}, "not both"),
    ({"problem": 3, "x": [0.1] * 64}, r"'problem' must be a string"),
])
def test_load_design_rejects(tmp_path, design, message):
    with pytest.raises(ValueError, match=message):
        load_design(_write(tmp_path / "d.json", design))


def test_load_design_physical_lengths_and_non_finite(tmp_path, tm):
    bad = json.loads(json.dumps(tm))
    bad["parameters"]["inertia"] = [0.1] * 4
    with pytest.raises(ValueError, match=r"d\.json: 'parameters\.inertia' must have 5 values, got 4"):
        load_design(_write(tmp_path / "d.json", bad))
    bad = json.loads(json.dumps(tm))
    bad["gains"] = bad["gains"][:8]
    with pytest.raises(ValueError, match=r"'gains' must have 9 values, got 8"):
        load_design(_write(tmp_path / "d.json", bad))
    (tmp_path / "nan.json").write_text('{"x": [' + ", ".join(["0.1"] * 63 + ["NaN"]) + "]}")
    with pytest.raises(ValueError, match=r"'x'\[63\] must be finite"):
        load_design(tmp_path / "nan.json")
    (tmp_path / "broken.json").write_text('{"x": [1, 2')
    with pytest.raises(ValueError, match=r"broken\.json: invalid JSON at line 1"):
        load_design(tmp_path / "broken.json")


def test_save_load_round_trip(tmp_path, tm, moderate_design):
    path = tmp_path / "x.json"
    save_design(path, x=moderate_design, variant="corrected", note="midpoint")
    design = load_design(path)
    assert design["variant"] == "corrected" and design["note"] == "midpoint"
    np.testing.assert_array_equal(design["x"], moderate_design)
    path = tmp_path / "p.json"
    save_design(path, parameters=tm["parameters"], gains=np.asarray(tm["gains"]))
    assert load_design(path)["parameters"] == tm["parameters"]
    with pytest.raises(ValueError, match="must have 64 values"):
        save_design(tmp_path / "bad.json", x=moderate_design[:-1])
    assert not (tmp_path / "bad.json").exists()


def test_write_json_atomic(tmp_path):
    path = tmp_path / "out.json"
    write_json_atomic(path, {"a": 1})
    write_json_atomic(path, {"a": [1.5, None]})
    assert json.loads(path.read_text()) == {"a": [1.5, None]}
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]  # no temporary file left
    with pytest.raises(ValueError):
        write_json_atomic(path, {"a": float("nan")})  # strict JSON; the old file stays
    assert json.loads(path.read_text()) == {"a": [1.5, None]}
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_evaluate_design_both_forms(problem, tm, moderate_design):
    result = evaluate_design(problem, tm)
    assert result.status[0] == "feasible" and result.samples[0] == problem.settings.n_steps + 1
    physical = {k: np.asarray(v) for k, v in tm["parameters"].items()}
    direct = problem.simulate_physical(**physical, gains=np.asarray(tm["gains"]))
    np.testing.assert_array_equal(result.objectives, direct.objectives)
    by_x = evaluate_design(problem, {"problem": PROBLEM, "x": list(moderate_design)})
    np.testing.assert_array_equal(by_x.objectives, problem.simulate(moderate_design).objectives)
    summary = result_summary(problem, result)
    assert set(summary) >= {"J1", "J2", "status", "failure", "violation_count", "constraint_distance",
                            "max_abs_torque", "torque_limit"}
    assert summary["torque_limit"] == [10.0, 10.0, 10.0] and len(summary["max_abs_torque"]) == 3
    json.dumps(summary, allow_nan=False)
    batch = replicate_design(tm, 3)
    assert batch["gains"].shape == (3, 9)
    assert np.all(np.abs(batch["gains"] / np.asarray(tm["gains"]) - 1) <= 1e-3)
    assert len(evaluate_design(problem, batch)) == 3


def test_design_keys_documented():
    assert DESIGN_KEYS == ("problem", "variant", "x", "parameters", "gains", "note", "robust")


# -- the command line ---------------------------------------------------------------
def test_version():
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0 and __version__ in result.output


def _table_value(output: str, quantity: str) -> str:
    """The value cell of ``quantity``'s row in the printed result table."""
    import re

    rows = [line for line in output.splitlines() if re.match(rf"^\W*{re.escape(quantity)}\s*[│|]", line)]
    assert len(rows) == 1, (quantity, output)
    return [cell.strip() for cell in re.split(r"[│|]", rows[0]) if cell.strip()][1]


def test_evaluate_tm_prints_objectives_and_status():
    result = runner.invoke(app, ["evaluate", PROBLEM, "--design", "tm"])
    assert result.exit_code == 0, result.output
    for word in ("J1", "J2", "violations", "constraint distance", "peak |u1|", "10 N m"):
        assert word in result.output
    assert _table_value(result.output, "status") == "feasible"  # the cell itself, not "feasible" in "infeasible"
    assert _table_value(result.output, "violations") == "0"


@pytest.mark.parametrize("design, status", [("sm", "failed"), ("moderate", "infeasible")])
def test_evaluate_status_cell_is_exact(tmp_path, moderate_design, design, status):
    """SM diverges with Euler (failed); the moderate design peaks at 11.1 N m over 10 s (infeasible)."""
    if design == "moderate":
        design = str(tmp_path / "moderate.json")
        save_design(design, x=moderate_design)
    result = runner.invoke(app, ["evaluate", PROBLEM, "--design", design])
    assert result.exit_code == 0, result.output
    assert _table_value(result.output, "status") == status


def test_evaluate_design_for_another_problem(tmp_path, tm):
    """A design naming another registered problem (the one-link arm example), or an unknown one."""
    import mechatron.examples.one_link_arm  # noqa: F401 (registers "one-link-arm")

    path = _write(tmp_path / "other.json", {**tm, "problem": "one-link-arm"})
    result = runner.invoke(app, ["evaluate", PROBLEM, "--design", str(path)])
    assert result.exit_code == 2
    assert f"other.json: the design is for problem 'one-link-arm', not '{PROBLEM}'" in " ".join(result.output.split())
    path = _write(tmp_path / "unknown.json", {**tm, "problem": "two-link-arm"})
    result = runner.invoke(app, ["evaluate", PROBLEM, "--design", str(path)])
    assert result.exit_code == 2 and "unknown problem 'two-link-arm'" in result.output


@pytest.mark.parametrize("option", ["--plot", "--json"])
def test_evaluate_output_into_a_missing_folder(tmp_path, option):
    target = tmp_path / "absent" / "out.png"
    result = runner.invoke(app, ["evaluate", PROBLEM, "--design", "tm", option, str(target)])
    assert result.exit_code == 2 and f"no directory {target.parent}" in result.output
    assert "J1" not in result.output  # refused before simulating
    assert not (tmp_path / "absent").exists()


def test_evaluate_plot_writes_png(tmp_path):
    out = tmp_path / "tracking.png"
    result = runner.invoke(app, ["evaluate", PROBLEM, "--design", "tm", "--plot", str(out)])
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_evaluate_json_writes_summary(tmp_path):
    out = tmp_path / "summary.json"
    result = runner.invoke(app, ["evaluate", PROBLEM, "--design", "tm", "--integrator", "rk4", "--json", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads(out.read_text())
    for key in ("J1", "J2", "status", "failure", "violation_count", "constraint_distance",
                "max_abs_torque", "torque_limit"):
        assert key in summary
    assert summary["status"] == "feasible" and summary["problem"]["integrator"] == "rk4"


def test_evaluate_design_file_of_63_values_fails(tmp_path):
    path = _write(tmp_path / "short.json", {"problem": PROBLEM, "x": [0.1] * 63})
    result = runner.invoke(app, ["evaluate", PROBLEM, "--design", str(path)])
    assert result.exit_code != 0
    assert "64" in result.output and "63" in result.output and "short.json" in result.output


def test_evaluate_x_form_file(tmp_path, moderate_design):
    path = tmp_path / "mid.json"
    save_design(path, x=moderate_design, variant="as-printed")
    result = runner.invoke(app, ["evaluate", PROBLEM, "--design", str(path)])
    assert result.exit_code == 0, result.output
    assert "as-printed" in result.output


def test_evaluate_unknown_problem_lists_valid_names():
    result = runner.invoke(app, ["evaluate", "no-such-problem", "--design", "tm"])
    assert result.exit_code == 2
    assert "serial-parallel-3dof" in result.output


def test_evaluate_missing_design_file(tmp_path):
    result = runner.invoke(app, ["evaluate", PROBLEM, "--design", str(tmp_path / "absent.json")])
    assert result.exit_code == 2 and "not found" in result.output


def test_bench_prints_rate():
    result = runner.invoke(app, ["bench", "--population", "50", "--repeats", "1"])
    assert result.exit_code == 0, result.output
    assert "evaluations per second" in result.output
    assert "100.0%" in result.output  # every TM copy runs the full horizon


# -- what a newcomer tripped over (issue 10) ------------------------------------------------
def _flat(text):
    return " ".join(text.split())


def test_evaluate_says_why_sm_fails_and_what_to_try():
    result = runner.invoke(app, ["evaluate", PROBLEM, "--design", "sm"])
    assert result.exit_code == 0, result.output
    out = _flat(result.output)
    assert "the closed loop went unstable" in out and "at t = 0.2 s" in out
    assert "try --integrator rk4" in out
    rk4 = runner.invoke(app, ["evaluate", PROBLEM, "--design", "sm", "--integrator", "rk4"])
    assert "feasible" in rk4.output and "failed:" not in rk4.output
    wide = runner.invoke(app, ["evaluate", "--help"], terminal_width=200, env={"COLUMNS": "200"})  # one line per option
    assert "sm needs --integrator rk4" in _flat(wide.output)


def test_evaluate_clear_messages_before_any_work(tmp_path):
    directory = runner.invoke(app, ["evaluate", PROBLEM, "--design", str(tmp_path)])
    assert directory.exit_code == 2 and "is a directory, not a design file" in _flat(directory.output)
    assert "Errno" not in directory.output
    typo = runner.invoke(app, ["evaluate", PROBLEM, "--design", "tmx"])
    assert typo.exit_code == 2 and "bundled example: tm, sm" in _flat(typo.output)
    bad_plot = runner.invoke(app, ["evaluate", PROBLEM, "--design", "tm", "--plot", str(tmp_path / "out.pgx")])
    assert bad_plot.exit_code == 2 and "extension '.pgx'; valid extensions:" in _flat(bad_plot.output)
    assert "J1" not in bad_plot.output  # refused before simulating


def test_help_is_not_cut_or_broken_mid_sentence():
    for args in (["--help"], ["optimize", "--help"], ["demo", "--help"], ["reproduce", "--help"]):
        result = runner.invoke(app, args, terminal_width=80, env={"COLUMNS": "80"})
        assert result.exit_code == 0
        assert "…" not in result.output, args  # no option name cut
    text = runner.invoke(app, ["optimize", "--help"], terminal_width=80, env={"COLUMNS": "80"}).output
    assert "--checkpoint-generations" in text
    top = runner.invoke(app, ["--help"], terminal_width=80, env={"COLUMNS": "80"}).output
    # the commands list shows one sentence per command, not a docstring broken at its line ends
    assert "Run MOEED, MODE, hybrid or DE in a resumable run directory." in _flat(top)
    assert "checkpoint.pkl" not in top


def test_fronts_use_the_papers_markers_and_say_when_marks_coincide():
    from matplotlib.markers import MarkerStyle

    from mechatron.experiments import paper1
    from mechatron.plotting import plot_fronts

    def shape(collection):
        return collection.get_paths()[0].vertices.round(6).tolist()

    def marker(symbol):
        style = MarkerStyle(symbol)
        return style.get_path().transformed(style.get_transform()).vertices.round(6).tolist()

    front = [[1e-7, 0.3], [1e-5, 0.2]]
    results = {"marked": {"TM": {"F": front[0]}, "SM": {"F": front[1]}}}
    marks = paper1.fig4_marks(results)
    fig = plot_fronts({"exp2": front}, marks=marks)
    by_label = {c.get_label(): c for c in fig.axes[0].collections}
    assert shape(by_label["paper TM"]) == shape(by_label["ours TM"]) == marker("^")  # the triangle
    assert shape(by_label["paper SM"]) == shape(by_label["ours SM"]) == marker("s")  # the square
    same = paper1.fig4_marks({"marked": {"TM": {"F": front[0]}, "SM": {"F": front[0]}}})
    assert "ours TM = ours SM (the same front point)" in same and len(same) == 3


def test_front_axes_give_meaning_and_units(problem):
    assert problem.objective_labels[0].startswith("J1, mean squared tracking error (m")
    assert problem.objective_labels[1] == "J2, mean squared torque (N² m²)"


def test_messages_keep_whole_lines_at_any_terminal_width(tmp_path):
    """A message naming a long path is one line however narrow the terminal (COLUMNS), so that what a
    user copies and what a test reads does not depend on the terminal's width."""
    out = tmp_path / ("a-long-directory-name-" * 4) / "run"
    narrow = CliRunner(env={"COLUMNS": "40"})
    made = narrow.invoke(app, ["optimize", "--problem", "pymoo:zdt1", "--algorithm", "moeed", "--evaluations", "300",
                               "--seed", "1", "--out", str(out)])
    assert made.exit_code == 0, made.output
    resumed = narrow.invoke(app, ["resume", str(out)])
    assert resumed.exit_code == 0, resumed.output
    line = next(line for line in resumed.output.splitlines() if "already complete" in line)
    assert str(out) in line, resumed.output


# -- what a newcomer tripped over, second trial (issue 23) ---------------------------------------
def test_evaluate_names_its_robust_options_as_optimize_does(tmp_path):
    text = _flat(runner.invoke(app, ["evaluate", "--help"], terminal_width=200, env={"COLUMNS": "200"}).output)
    assert "--robust-statistic" in text and "--robust-seed" in text
    assert " --statistic " not in text and " --seed " not in text  # the earlier names are hidden aliases
    alone = runner.invoke(app, ["evaluate", PROBLEM, "--design", "tm", "--robust-seed", "3"])
    assert alone.exit_code == 2 and "--robust-statistic and --robust-seed apply with --robust SPEC" in _flat(alone.output)
    both = runner.invoke(app, ["evaluate", PROBLEM, "--design", "tm", "--robust", "initial-state:2:0.1",
                               "--robust-seed", "3", "--seed", "4"])
    assert both.exit_code == 2 and "give --robust-seed only (--seed is its earlier name)" in _flat(both.output)


def test_optimize_help_says_evaluations_is_required():
    text = _flat(runner.invoke(app, ["optimize", "--help"], terminal_width=200, env={"COLUMNS": "200"}).output)
    evaluations = text[text.index("--evaluations"):text.index("--seed")]
    assert "required" in evaluations and "--switch-generation" in evaluations


def test_progress_line_keeps_the_key_figure_at_80_columns():
    import io

    from rich.console import Console

    from mechatron.cli import _run_progress

    def rendered(total, row):
        progress, update = _run_progress(total, "table2/G1600-run1")
        update(row)
        console = Console(width=80, file=io.StringIO())
        console.print(progress.make_tasks_table(progress.tasks))
        return console.file.getvalue()

    hybrid = rendered(160_100, {"evaluations": 160_100, "generation": 1600, "phase": "de", "best_J": -0.8143541,
                                "best_feasible": False, "feasible_fraction": 0.0})
    assert "de J -0.814354 infeasible · gen 1,600" in hybrid and "ETA" in hybrid
    moeed = rendered(960_000, {"evaluations": 960_000, "generation": 6575, "archive_size": 100,
                               "feasible_fraction": 0.12})
    assert moeed.startswith("archive 100 · gen 6,575 · 960,000/960,000") and "ETA" in moeed
    assert all(len(line) <= 80 for line in hybrid.splitlines() + moeed.splitlines())


def test_reproduce_lines_are_words_not_python_dicts():
    from mechatron.cli import _best_text, _options_text

    assert _best_text({"F": [1e300], "status": "failed", "found_by": "de"}) == "best J failed, found by de"
    assert _best_text({"F": [-0.92831], "status": "feasible", "found_by": "sqp"}) == \
        "best J -0.92831 (feasible, found by sqp)"
    assert _options_text({"pop_size": 100, "sqp_max_iter": 0}) == "pop_size=100, sqp_max_iter=0"
    assert _options_text({}) == "defaults"


def test_run_json_and_help_do_not_point_into_our_records():
    import re

    from mechatron.problems import get_problem

    problem = get_problem(PROBLEM)
    text = json.dumps(problem.describe()) + json.dumps(get_problem("five-bar").describe())
    text += runner.invoke(app, ["study", "--help"], terminal_width=200, env={"COLUMNS": "200"}).output
    assert not re.search(r"SPEC \d|issue \d", text), re.findall(r".{40}(?:SPEC \d|issue \d).{10}", text)


def test_run_summary_of_a_failed_best_design_says_failed(capsys):
    from types import SimpleNamespace

    from mechatron.cli import _print_summary

    summary = SimpleNamespace(out_dir="runs/x", status="complete", generations=2, evaluations=200, budget=200,
                              best={"F": [1e300], "status": "failed", "found_by": "de"}, archive_size=0,
                              elapsed_seconds=1.0, paths={}, warnings=[])
    _print_summary(summary)
    out = capsys.readouterr().out
    assert "— (failed)" in out and "1e+300" not in out
