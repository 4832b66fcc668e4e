"""``mechatron evaluate five-bar``: named reference designs, design files, the summary and the figure.

One full-length simulation per test (the kernel compiles once per session).
"""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from mechatron.cli import app
from mechatron.io import reference_design, save_design
from mechatron.problems import get_problem

runner = CliRunner()


@pytest.fixture(scope="module")
def five_bar():
    return get_problem("five-bar")


@pytest.fixture(scope="module")
def synergetic_summary(tmp_path_factory):
    out = tmp_path_factory.mktemp("evaluate")
    result = runner.invoke(app, ["evaluate", "five-bar", "--design", "synergetic", "--json", str(out / "s.json"),
                                 "--plot", str(out / "s.png")])
    assert result.exit_code == 0, result.output
    return result.output, json.loads((out / "s.json").read_text()), out / "s.png"


def test_synergetic_summary_matches_the_paper_where_it_should(synergetic_summary):
    output, summary, _ = synergetic_summary
    for word in ("J1", "J2", "J3", "q3_range", "q4_range", "peak |u1|", "5 N m", "feasible", "rk4"):
        assert word in output
    assert summary["status"] == "feasible" and summary["problem"]["problem"] == "five-bar"
    assert summary["J3"] == pytest.approx(-0.929283, abs=2e-3)  # paper Table 5
    assert summary["J"] == pytest.approx(summary["J1"] + summary["J2"] + summary["J3"], rel=1e-12)
    # both motors reach the 5 N m limit without passing it (paper section 5)
    assert all(4.9 < peak <= 5.0 for peak in summary["max_abs_torque"])
    task = summary["along_task"]
    # unactuated ranges near the paper's [-2.62, -0.98] and [0.76, 2.47] rad
    np.testing.assert_allclose(task["q3_range"], [-2.62, -0.98], atol=0.1)
    np.testing.assert_allclose(task["q4_range"], [0.76, 2.47], atol=0.1)
    assert 0 < task["manipulability_range"][0] < task["manipulability_range"][1] <= 0.5
    # the start is off the circle (x(0) is not the IK of the first point); later it tracks it within 1 mm
    assert task["max_path_error"] > 0.01 and task["max_path_error_after_0.5s"] < 1e-3


def test_plot_is_a_png(synergetic_summary):
    path = synergetic_summary[2]
    assert path.stat().st_size > 10_000 and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_design_file_gives_the_same_numbers(tmp_path, five_bar, synergetic_summary):
    x = five_bar.reference_designs()["synergetic"]
    path = tmp_path / "syn.json"
    save_design(path, problem="five-bar", x=x)
    out = tmp_path / "file.json"
    result = runner.invoke(app, ["evaluate", "five-bar", "--design", str(path), "--json", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads(out.read_text())
    assert summary["J"] == synergetic_summary[1]["J"]
    assert summary["along_task"] == synergetic_summary[1]["along_task"]


def test_reference_design_dict(five_bar):
    design = reference_design(five_bar, "sequential")
    assert design["problem"] == "five-bar" and design["variant"] == "corrected" and len(design["x"]) == 51
    assert reference_design(five_bar, "tm") is None


def test_unreachable_design_is_a_failed_outcome(tmp_path, five_bar):
    x = five_bar.reference_designs()["synergetic"].copy()
    x[0:4] = 0.035  # every link 3.5 cm: the circle about (0.15, 0.30) is out of reach
    path = tmp_path / "short_links.json"
    save_design(path, problem="five-bar", x=x)
    out = tmp_path / "failed.json"
    result = runner.invoke(app, ["evaluate", "five-bar", "--design", str(path), "--json", str(out),
                                 "--plot", str(tmp_path / "failed.png")])
    assert result.exit_code == 0, result.output
    summary = json.loads(out.read_text())
    assert summary["status"] == "failed" and summary["failure"]
    assert summary["J1"] is None and summary["along_task"]["q3_range"] is None
    assert (tmp_path / "failed.png").exists()


def test_wrong_width_and_wrong_problem(tmp_path):
    short = tmp_path / "short.json"
    short.write_text(json.dumps({"problem": "five-bar", "x": [0.1] * 50}))
    result = runner.invoke(app, ["evaluate", "five-bar", "--design", str(short)])
    assert result.exit_code == 2 and "51" in result.output and "50" in result.output
    result = runner.invoke(app, ["evaluate", "five-bar", "--design", "tm"])
    assert result.exit_code == 2 and "serial-parallel-3dof" in result.output
