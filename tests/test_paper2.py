"""The seed 001 reproduction at a tiny budget: published designs, sequential design, figures, resume."""

import json

import pytest
from typer.testing import CliRunner

from mechatron.cli import app
from mechatron.experiments import paper2


def test_budget_checks():
    with pytest.raises(ValueError, match="scale must be a number > 0"):
        paper2.analyse("unused", scale=0)
    with pytest.raises(ValueError, match="runs must be an integer >= 1"):
        paper2.analyse("unused", runs=0)
    assert paper2.generations(100, 0.001) == 2 and paper2.generations(300, 0.5) == 150
    assert [paper2.verdict(v) for v in (True, False)] == ["confirmed", "**not confirmed**"]
    assert paper2.verdict(None, "no run") == "*inconclusive* (no run)"


def test_reproduce_paper2_tiny(tmp_path):
    out = tmp_path / "paper2"
    args = ["reproduce", "paper2", "--scale", "0.01", "--runs", "1", "--out", str(out)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    summary = (out / "summary.md").read_text()
    assert "## Claims" in summary and "Table 4" in summary and "Fig. 14" in summary
    for name in ("fig7_modulus.png", "fig11_dead_zone_errors.png", "fig10_compensated.png", "fig14_lemniscate.png",
                 "table3_5.csv", "results.json", "sequential/seed1.json"):
        assert (out / name).stat().st_size > 0, name
    results = json.loads((out / "results.json").read_text())
    syn = results["designs"]["synergetic"]
    assert syn["status"] == "feasible" and abs(syn["along_task"]["J3"] + 0.929283) < 2e-3
    # Table 4 comes out of our link geometry within the printed digits (+-1 in the last one)
    for ours, paper in zip(syn["inertial"]["mass"], paper2.PAPER_TABLE4["synergetic"]["mass"]):
        assert ours == pytest.approx(paper, abs=2e-4)
    # the inverse of eq. 28 undoes the dead zone exactly; without it the errors grow
    dz = results["dead_zone"]
    assert dz["compensated"]["max_error"] == pytest.approx(dz["none"]["max_error"], rel=1e-9)
    assert dz["uncompensated"]["max_error"] > 2 * dz["compensated"]["max_error"]
    verdicts = {claim: verdict for claim, verdict, _ in paper2.claims(results)}
    assert all(v in ("confirmed", "**not confirmed**") or v.startswith("*inconclusive* (") for v in verdicts.values())
    assert len(verdicts) >= 12
    seq = json.loads((out / "sequential" / "seed1.json").read_text())
    assert len(seq["x"]) == 51 and seq["stage1_generations"] >= 1 and seq["evaluations"]["stage2"] > 0
    # a rerun reuses the cached sequential design; another scale into the same folder is refused
    again = CliRunner().invoke(app, args)
    assert again.exit_code == 0, again.output
    assert json.loads((out / "sequential" / "seed1.json").read_text()) == seq
    other = CliRunner().invoke(app, ["reproduce", "paper2", "--scale", "0.02", "--runs", "1", "--out", str(out)])
    assert other.exit_code == 2 and "another --out" in other.output
