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


# -- claim verdicts --------------------------------------------------------------------------------
def _results(n=0, D=float("nan"), S=float("nan"), minutes=(0.2, 0.0, 0.0, 0.0, 0.1), runs=1, marked=None):
    """A results dict shaped like paper1.analyse's: ``n``, ``D``, ``S`` per experiment (exp1..exp5)."""
    names = ["exp1", "exp2", "exp3", "exp4", "exp5"]
    n, D, S = ({k: v for k, v in zip(names, x)} if isinstance(x, tuple) else dict.fromkeys(names, x)
               for x in (n, D, S))

    def rows(k, name):
        return [dict(experiment=name, run=r + 1, sizes=[n[name]] * (8 if name == "exp5" else 4), n=n[name] + r, D=D[name] + 0.001 * r,
                     S=S[name], minutes=minutes[k] + 0.01 * r, evaluations=1000, size_at_switch=min(n[name], 5))
                for r in range(runs)]

    table2 = {name: rows(k, name) for k, name in enumerate(names[:4])}
    front = {name: dict(n=n[name], D=D[name], S=S[name]) for name in names}
    dominance = {name: dict(mode_points=n["exp5"], dominated_by_moeed=n["exp5"] if n[name] else 0,
                            moeed_points_dominated_by_mode=0) for name in names[:4]}
    return dict(scale=0.01, runs=runs, table2=table2, table3=rows(4, "exp5"), table4=front, dominance=dominance,
                filtered={name: [] for name in names}, marked=marked or {}, normalisers=dict(runs=[1, 1],
                                                                                            filtered=[1, 1]))


def test_no_claim_is_confirmed_on_empty_nan_or_tied_data():
    """--scale 0.01 --runs 1: empty archives everywhere, D and S NaN, run times tied."""
    verdicts = {text: v for text, v, _ in paper1.claims(_results())}
    assert len(verdicts) == 12
    assert not [t for t, v in verdicts.items() if v.status != "inconclusive"]
    for text, v in verdicts.items():
        assert v.reason, text
    assert "no exhaustive exploitation ran" in next(v.reason for t, v in verdicts.items()
                                                    if t.startswith("Run time grows"))


def test_claims_decided_on_data_that_carry_them():
    good = _results(n=(400, 500, 300, 200, 15), D=(0.3, 0.4, 0.5, 0.6, 1.1), S=(0.002, 0.001, 0.003, 0.002, 0.09),
                    minutes=(36.0, 31.0, 26.0, 21.0, 30.0), runs=3)
    verdicts = {text: v.status for text, v, _ in paper1.claims(good)}
    assert verdicts["More exploitation generations give better trade-offs: D rises from EEF 0.4 to 0.9 (Table 2)"] \
        == "confirmed"
    assert verdicts["Filtered fronts: MOEED holds at least 10x MODE's non-dominated solutions (Table 4)"] \
        == "confirmed"
    assert verdicts["Every MODE solution is dominated by each MOEED experiment's filtered front (Table 4)"] \
        == "confirmed"
    assert verdicts["Best filtered front (lowest D) is experiment 2, worst is experiment 5 (Table 4)"] \
        == "not confirmed"  # exp1 has the lowest D here
    assert verdicts["Run time grows with the share of exploitation generations (Table 2)"] == "confirmed"
    # ties do not pass a >=: run times 0.2, 0.0, 0.0, 0.0 do not "grow with the exploitation share"
    tied = _results(n=(400, 500, 300, 200, 15), D=(0.3, 0.4, 0.5, 0.6, 1.1), S=0.002, minutes=(0.2, 0, 0, 0, 0))
    v = next(v for t, v, _ in paper1.claims(tied) if t.startswith("Run time grows"))
    assert v.status == "inconclusive" and "equal" in v.reason
    # D's order within the run-to-run spread: inconclusive, not confirmed
    close = _results(n=(400, 500, 300, 200, 15), D=(0.300, 0.3001, 0.3002, 0.3003, 1.1), S=0.002,
                     minutes=(36.0, 31.0, 26.0, 21.0, 30.0), runs=3)
    v = next(v for t, v, _ in paper1.claims(close) if t.startswith("More exploitation"))
    assert v.status == "inconclusive" and "spread" in v.reason


def test_report_marks_inconclusive_claims_and_missing_figures(tmp_path):
    summary = paper1.write_report(_results(), tmp_path, "mechatron reproduce paper1 --scale 0.01 --runs 1",
                                  {"Fig. 3, filtered fronts": "fig3.png"},
                                  missing_figures={"Figs. 5-7": "experiment 2's filtered front is empty"})
    text = summary.read_text()
    section = text.split("## Claims of section 4")[1].split("\n## ")[0]
    claims = [line for line in section.splitlines() if line.startswith("| ")][1:]  # below the header
    assert len(claims) == 12 and all("*inconclusive*" in line for line in claims)
    assert "| confirmed |" not in text
    assert "Figs. 5-7 not drawn: experiment 2's filtered front is empty" in text
