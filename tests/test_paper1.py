"""The seed 000 reproduction pipeline at a tiny budget: plan, runs, analysis, report."""

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from mechatron.cli import app
from mechatron.experiments import paper1


def test_plan_follows_the_paper():
    plan = paper1.run_configs(scale=1.0, runs=5)
    assert list(plan) == ["exp1", "exp2", "exp3", "exp4", "exp5"]
    assert plan["exp1"][0].evaluations == 960_100  # G_max 6000, EEF 0.4 (initial population included)
    assert plan["exp5"][0].evaluations == 960_100 and plan["exp5"][0].algorithm == "mode"
    assert plan["exp5"][0].engine_config().max_generations == 9600
    assert [c.engine_config().max_generations for c in (plan[e][0] for e in ("exp2", "exp3", "exp4"))] == [6000] * 3
    assert [c.seed for c in plan["exp3"]] == [1, 2, 3, 4, 5]
    order = [(name, c.seed) for name, c, _ in paper1.planned_runs("out", 1.0, 2)]
    assert order[:5] == [(f"exp{k}", 1) for k in range(1, 6)] and order[5] == ("exp1", 2)
    with pytest.raises(ValueError, match="scale must be > 0"):
        paper1.run_configs(scale=0)
    with pytest.raises(ValueError, match="runs must be an integer >= 1"):
        paper1.run_configs(runs=0)


def test_initial_state_perturbations():
    perturbed = paper1.initial_state_perturbations()
    assert len(perturbed) == 20
    factors = sorted(f for f, _ in perturbed)
    np.testing.assert_allclose(factors, sorted([s * 0.1 * k for k in range(1, 11) for s in (1, -1)]))
    f, x0 = perturbed[0]
    np.testing.assert_allclose(x0[:3], np.array([1.6, 2.76, 0.82]) * (1 + f))


def test_nearest_marked_uses_log_distance():
    F = np.array([[1e-7, 0.3], [5e-8, 0.5], [1e-5, 0.2]])
    assert paper1.nearest_marked(F, (5.22e-8, 0.231)) == 0
    assert paper1.nearest_marked(F, (9.9e-6, 0.211)) == 2


def _run_files(out):
    """Bytes and mtimes of every file in the run directories under ``out`` (out/expK/runR/*)."""
    return {str(p.relative_to(out)): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted(out.glob("exp*/run*/*")) if p.is_file() and p.name != ".lock"}


def _rows(front):
    return {tuple(float(v) for v in row) for row in np.asarray(front, dtype=float).reshape(-1, 2)}


@pytest.mark.slow
def test_reproduce_end_to_end(tmp_path, monkeypatch):
    from mechatron.algorithms import MOEEDEngine
    from mechatron.metrics import non_dominated

    out = tmp_path / "paper1"
    result = CliRunner().invoke(app, ["reproduce", "paper1", "--scale", "0.025", "--runs", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    summary = (out / "summary.md").read_text()
    assert "## Claims of section 4" in summary and summary.count("| ") > 40
    for name in ("fig3_filtered_fronts.png", "fig4_marked.png", "table4_filtered.csv", "results.json"):
        assert (out / name).stat().st_size > 0
    results = json.loads((out / "results.json").read_text())
    assert set(results["table4"]) == {"exp1", "exp2", "exp3", "exp4", "exp5"}
    assert set(results["marked"]) == set(paper1.MARKERS)  # the marked-design loop ran for both markers
    for label, marked in results["marked"].items():
        assert marked["status"] == "feasible" and len(marked["perturbed"]) == 20
        assert (out / f"fig5_6_{label}.png").exists() and (out / f"fig7_{label}_links.png").exists()
        assert tuple(marked["F"]) in _rows(results["filtered"]["exp2"])  # a member of experiment 2's front
    # every filtered front is the non-dominated set of its own runs' archive members
    for name, front in results["filtered"].items():
        members = np.array([[float(row["J1"]), float(row["J2"])] for run in sorted((out / name).glob("run*"))
                            for row in csv.DictReader(open(run / "pareto.csv", newline=""))]).reshape(-1, 2)
        assert len(front) > 0 and np.all(non_dominated(front))
        assert _rows(front) <= _rows(members)
        assert _rows(front) == _rows(members[non_dominated(members)])
        assert results["table4"][name]["n"] == len(front)
    # a rerun resumes: nothing is recomputed (no generation asked or told, run files unchanged) ...
    before = _run_files(out)
    assert len(before) >= 5 * 4

    def no_recomputation(*args, **kwargs):
        raise AssertionError("a finished run was recomputed")

    with monkeypatch.context() as patch:
        patch.setattr(MOEEDEngine, "ask", no_recomputation)
        patch.setattr(MOEEDEngine, "tell", no_recomputation)
        again = CliRunner().invoke(app, ["reproduce", "paper1", "--scale", "0.025", "--runs", "1", "--out", str(out)])
    assert again.exit_code == 0, again.output
    assert _run_files(out) == before
    assert json.loads((out / "results.json").read_text())["filtered"] == results["filtered"]
    # ... and another scale into the same folder is refused
    other = CliRunner().invoke(app, ["reproduce", "paper1", "--scale", "0.05", "--runs", "1", "--out", str(out)])
    assert other.exit_code != 0 and "another configuration" in other.output
