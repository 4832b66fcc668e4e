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
    assert DESIGN_KEYS == ("problem", "variant", "x", "parameters", "gains", "note")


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
    path = _write(tmp_path / "other.json", {**tm, "problem": "one-link-arm"})
    result = runner.invoke(app, ["evaluate", PROBLEM, "--design", str(path)])
    assert result.exit_code == 2
    assert "other.json" in result.output and "'one-link-arm'" in result.output and PROBLEM in result.output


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
