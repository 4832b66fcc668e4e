"""The seed 001 reproduction at a tiny budget: published designs, sequential design, figures, resume."""

import json

import numpy as np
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


TABLE2_ARGS = ["--table2-scale", "0.003", "--table2-gmax", "100,1000", "--table2-pop-size", "8", "--table2-runs", "2"]


def test_reproduce_paper2_tiny(tmp_path):
    out = tmp_path / "paper2"
    args = ["reproduce", "paper2", "--scale", "0.01", "--runs", "1", "--out", str(out), *TABLE2_ARGS]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    summary = (out / "summary.md").read_text()
    assert "## Claims" in summary and "Table 4" in summary and "Fig. 14" in summary
    for name in ("fig7_modulus.png", "fig11_dead_zone_errors.png", "fig10_compensated.png", "fig14_lemniscate.png",
                 "table3_5.csv", "results.json", "sequential/seed1.json"):
        assert (out / name).stat().st_size > 0, name
    results = json.loads((out / "results.json").read_text())
    syn = results["designs"]["synergetic"]
    assert syn["status"] == "feasible" and abs(syn["along_task"]["J3"] + 0.929283) < 2e-5  # Fig. 4's n + 1 samples
    # Table 4 comes out of our link geometry within the printed digits (+-1 in the last one)
    for ours, paper in zip(syn["inertial"]["mass"], paper2.PAPER_TABLE4["synergetic"]["mass"]):
        assert ours == pytest.approx(paper, abs=2e-4)
    # the inverse of eq. 28 undoes the dead zone exactly; without it the errors grow
    dz = results["dead_zone"]
    assert dz["compensated"]["max_error"] == pytest.approx(dz["none"]["max_error"], rel=1e-9)
    assert dz["uncompensated"]["max_error"] > 2 * dz["compensated"]["max_error"]
    verdicts = {claim: verdict for claim, verdict, _ in paper2.claims(results)}
    assert all(v in ("confirmed", "**not confirmed**") or v.startswith(("*inconclusive* (",
                                                                        "**not reproducible from the printed data** ("))
               for v in verdicts.values())
    assert len(verdicts) >= 13
    if results["designs"]["sequential (ours)"]["status"] != "feasible":  # a tiny scale decides nothing from it
        assert all(v.startswith("*inconclusive*") for c, v in verdicts.items() if c.startswith("Section 4, our"))
    assert "**not reproducible from the printed data**" in summary and "feasible within the printed digits" in summary
    assert (out / "fig6_de_phase.png").stat().st_size > 0 and "## Table 2" in summary
    table2 = (out / "table2.csv").read_text().splitlines()
    assert table2[0].startswith("G_paper,G,seed") and len(table2) == 1 + 2 * 2
    assert sum("Table 2" in claim or "Section 3.3" in claim for claim in verdicts) >= 5
    seq = json.loads((out / "sequential" / "seed1.json").read_text())
    assert len(seq["x"]) == 51 and seq["stage1_generations"] >= 1 and seq["evaluations"]["stage2"] > 0
    # a rerun reuses the cached sequential design; another scale into the same folder is refused
    again = CliRunner().invoke(app, args)
    assert again.exit_code == 0, again.output
    assert json.loads((out / "sequential" / "seed1.json").read_text()) == seq
    other = CliRunner().invoke(app, ["reproduce", "paper2", "--scale", "0.02", "--runs", "1", "--out", str(out),
                                     "--table2-gmax", "none"])
    assert other.exit_code == 2 and "another --out" in other.output


# -- Table 2 / Fig. 6 ------------------------------------------------------------------------------
def test_table2_sweep_and_configs():
    assert paper2.parse_gmax("1600, 100,100") == (100, 1600) and paper2.parse_gmax("all") == paper2.TABLE2_GMAX
    assert paper2.parse_gmax("none") == ()
    for bad in ("10,x", "0,5"):
        with pytest.raises(ValueError, match="G_max"):
            paper2.parse_gmax(bad)
    # scale 0.01: 100 and 200 -> 2 (merged), 1600 -> 16; never below 2 generations
    assert paper2.table2_sweep(0.01, (100, 200, 1600)) == {2: [100, 200], 16: [1600]}
    config = paper2.hybrid_run_config(16, seed=3, pop_size=10)
    engine = config.engine_config()
    assert (engine.switch_generation, engine.pop_size, engine.sqp_max_iter, engine.sqp_tol) == (16, 10, 50, 1e-10)
    assert config.evaluations == 10 * 17 and config.seed == 3 and config.algorithm == "hybrid"
    de = paper2.de_run_config(171, seed=3, pop_size=10).engine_config()
    assert de.sqp_max_iter == 0 and de.evaluations() >= 171 > de.evaluations() - 10  # whole generations, rounded up
    with pytest.raises(ValueError, match="pop_size must be an integer >= 4"):
        list(paper2.planned_table2("unused", 0.1, 1, (100,), pop_size=3))


def _record(seed, J, status="feasible", generations=10, all_feasible=None, fe=(), fne=(), sqp_start=True):
    gens = list(range(len(fe)))
    return dict(seed=seed, J=J, status=status, evaluations=100, seconds=1.0, generations=generations,
                all_feasible_generation=all_feasible, feasible_gmax=sqp_start,
                sqp=dict(start_feasible=sqp_start, diverged=status != "feasible"),
                history=dict(generation=gens, FE_generation=list(fe), FNE_generation=list(fne),
                             NS_generation=[0] * len(fe)))


def _claims(t):
    return {claim.split(": ", 1)[1]: v for claim, v, _ in paper2.table2_claims(t)}


def test_table2_claims_follow_the_shared_rule():
    feasible = lambda js: {str(s): _record(s, j) for s, j in enumerate(js, start=1)}
    infeasible = {str(s): _record(s, None, "infeasible") for s in (1, 2)}
    evals = "the hybrid ends better than DE alone at equal simulations (G_max 200, ours 20)"
    wall = "the hybrid ends better than DE alone at equal wall time (G_max 200, ours 20)"
    t = {"sweep": {"10": [100], "20": [200]}, "hybrid": {"10": feasible([-0.90, -0.91]),
         "20": feasible([-0.95, -0.96])}, "de_evals": {"20": feasible([-0.80, -0.81])}, "de_time": {"20": infeasible}}
    v = _claims(t)
    assert v[evals].status == "confirmed"
    assert v[wall].status == "confirmed"  # feasible beats infeasible
    assert "0 seed(s) with both runs" in v["the hybrid ends better than DE alone at equal simulations "
                                          "(G_max 100, ours 10)"].reason  # no DE run at G = 10
    assert v["a larger G_max does not always give a better J*"].status == "not confirmed"  # here it always did
    assert v["the SQP from an infeasible start diverges (small G_max)"].status == "inconclusive"  # no infeasible start
    assert v["FE > FNE once all members are feasible"].status == "inconclusive"  # never all feasible
    # DE better, a worse J* at the larger G_max, FE > FNE after the all-feasible generation, divergence
    t["de_evals"]["20"] = feasible([-0.99, -0.98])
    t["hybrid"]["20"] = {str(s): _record(s, j, all_feasible=2, fe=(5, 6, 9, 9, 8), fne=(5, 4, 1, 1, 2))
                         for s, j in ((1, -0.70), (2, -0.71))}
    t["hybrid"]["10"] = {str(s): _record(s, None, "infeasible", sqp_start=False) for s in (1, 2)}
    v = _claims(t)
    assert v[evals].status == "not confirmed"
    assert "equal simulations (G_max 100, ours 10)" not in " ".join(v)  # nothing feasible at G = 10: no row
    assert v["FE > FNE once all members are feasible"].status == "confirmed"
    assert v["the SQP from an infeasible start diverges (small G_max)"].status == "confirmed"
    assert v["a larger G_max does not always give a better J*"].status == "inconclusive"  # one feasible G only
    t["hybrid"]["10"]["2"] = _record(2, -0.5, "feasible", sqp_start=False)  # an infeasible start that converged
    assert _claims(t)["the SQP from an infeasible start diverges (small G_max)"].status == "not confirmed"
    # one seed, or nothing feasible: inconclusive
    one = {**t, **{k: {G: {"1": rs["1"]} for G, rs in t[k].items()} for k in ("hybrid", "de_evals", "de_time")}}
    assert "at least 2" in _claims(one)[evals].reason
    none = {**t, "hybrid": {"20": infeasible}, "de_evals": {"20": infeasible}, "de_time": {"20": infeasible}}
    assert _claims(none)["the hybrid ends better than DE alone at equal simulations"].reason == \
        "no run found a feasible design"
    # a seed where neither run is feasible (one trapped DE trajectory) is left out, and said so
    trapped = {"sweep": {"20": [200]}, "de_time": {},
               "hybrid": {"20": {**feasible([-0.95, -0.96]), "3": _record(3, None, "infeasible")}},
               "de_evals": {"20": {**feasible([-0.80, -0.81]), "3": _record(3, None, "infeasible")}}}
    rows = {claim.split(": ", 1)[1]: (v, ours) for claim, v, ours in paper2.table2_claims(trapped)}
    v, ours = rows[evals]
    assert v.status == "confirmed" and "left out: seed 3 (neither run feasible)" in ours
    v, ours = rows["a larger G_max does not always give a better J*"]
    assert "left out: seed 3 (no feasible J* at any G_max)" in ours
    trapped["hybrid"]["20"]["2"] = _record(2, None, "infeasible")
    trapped["de_evals"]["20"]["2"] = _record(2, None, "infeasible")
    assert "1 seed(s) where either run found a feasible design" in _claims(trapped)[evals].reason


def test_table2_runs_on_disk(tmp_path):
    """The tiny sweep of test_reproduce_paper2_tiny's budget, read back: counts, budgets, determinism."""
    out = tmp_path / "t2"
    gmax, scale = (100, 1000), 0.003  # G = 2 and 3, NP 8, seeds 1, 2
    paper2.run_table2(out, scale, 2, gmax, pop_size=8)
    t = paper2.analyse_table2(out, scale, 2, gmax, pop_size=8)
    assert t["missing"] == [] and t["largest"] == "3" and set(t["hybrid"]) == {"2", "3"}
    for seed in ("1", "2"):
        small, large = t["hybrid"]["2"][seed], t["hybrid"]["3"][seed]
        # the DE phase does not depend on G_max: the G = 2 run is the G = 3 run's first two generations
        k = large["history"]["generation"].index(2)
        assert small["FE"] == sum(large["history"]["FE_generation"][:k + 1])
        assert small["FE"] + small["FNE"] + small["NS"] == 8 * 3 and large["FE"] + large["FNE"] + large["NS"] == 8 * 4
        q = small["sqp"]
        assert q is not None and small["evaluations"] == 8 * 3 + q["FE"] + q["FNE"] + q["NS"]
        # a fork's own share: beyond its trunk's generation G (the budget line adds the trunks once)
        assert small["own_evaluations"] == q["FE"] + q["FNE"] + q["NS"] and 0 < small["own_seconds"] < small["seconds"]
        assert t["trunks"][seed]["evaluations"] == 8 * 4
        # DE (a): at least the simulations the hybrid spent, less than one generation more
        for G, hybrid in (("2", small), ("3", large)):
            de = t["de_evals"][G][seed]
            assert de["algorithm"] == "de" and hybrid["evaluations"] <= de["evaluations"] < hybrid["evaluations"] + 8
            assert t["de_time"][G][seed]["budget"] >= 16
    # every run of a seed forks one DE trajectory, kept at each G of the sweep
    for seed in ("1", "2"):
        trunk = out / "table2" / f"de_trunk_seed{seed}"
        assert sorted(p.name for p in (trunk / "kept").iterdir()) == ["checkpoint_2.npz", "checkpoint_3.npz"]
        for name in ("gmax", "de_evals", "de_time"):
            forked = json.loads((out / "table2" / f"{name}_2_seed{seed}" / "run.json").read_text())["forked_from"]
            assert forked["generation"] == 2 and forked["run"] == str(trunk)
    rows = paper2.table2_rows(t)
    assert len(rows) == 4 and all((r["J_star"] == "Div.") == (r["feasibility"] == "U" and r["final_status"] != "feasible")
                                  for r in rows)
    fig6 = paper2.fig6_series(t)
    assert fig6["G"] == 3 and len(fig6["generation"]) == 4 and fig6["mean_violations"].shape == (4,)
    # a second pass skips every finished run (the wall-time budget stays the stored one)
    stamp = (out / "table2" / "de_time_3_seed1" / "run.json").read_text()
    paper2.run_table2(out, scale, 2, gmax, pop_size=8)
    assert (out / "table2" / "de_time_3_seed1" / "run.json").read_text() == stamp


# -- issue 21: Table 5's J1 + J2, print precision, tiny-scale verdicts -----------------------------
@pytest.fixture(scope="module")
def evidence():
    return paper2.tracking_evidence()


@pytest.fixture(scope="module")
def precision():
    return paper2.print_precision()


@pytest.mark.slow
def test_table5_tracking_evidence(evidence):
    """The peak torque is the t = 0 torque kp e(0) + kd dr(0); as the links' masses and inertias go to
    zero J1 + J2 falls towards sum e0^2 kd / (2 kp) (0.00098 synergetic, 0.001165 sequential), where
    the paper's sequential 0.00121 sits; the ratio sequential / synergetic is 1.24 ours, 1.043 printed."""
    from mechatron.experiments.claims import NOT_REPRODUCIBLE

    for name in ("synergetic", "sequential"):
        e = evidence[name]
        np.testing.assert_allclose(np.abs(e["t0_torque"]), e["peak"], rtol=1e-12)
        light = [e["light"][s] for s in sorted(e["light"], reverse=True)]  # scales 1, 0.1, 0.01
        assert light[0] == pytest.approx(e["tracking"], rel=1e-12)
        assert light[0] > light[1] > light[2] > e["floor"] and light[2] < 1.02 * e["floor"]
    assert evidence["synergetic"]["floor"] == pytest.approx(0.00098, abs=1e-6)
    assert evidence["sequential"]["floor"] == pytest.approx(0.001165, abs=1e-6)
    assert 1.0 < evidence["sequential"]["paper_over_floor"] < 1 + paper2.FLOOR_MARGIN
    assert evidence["ratio"]["ours"] == pytest.approx(1.242, abs=2e-3)
    assert evidence["ratio"]["paper"] == pytest.approx(1.043, abs=1e-3)
    v = paper2.tracking_verdict(evidence["synergetic"]["tracking"], evidence)
    assert v.status == NOT_REPRODUCIBLE and "0.000980" in v.reason and "1.043 in the paper" in v.reason
    assert paper2.tracking_verdict(0.00117, evidence).status == "confirmed"
    far = {**evidence, "sequential": {**evidence["sequential"], "paper_over_floor": 1.5}}
    assert paper2.tracking_verdict(0.00203, far).status == "not confirmed"  # no floor argument: a plain miss


@pytest.mark.slow
def test_published_designs_feasible_within_their_printed_digits(precision):
    """Issue 21, point 3: the sequential design's 5.001 N m is within what Table 3's 4 decimals allow
    (a first-order bound on u(0), checked by simulating the worst corner)."""
    seq, syn = precision["sequential"], precision["synergetic"]
    assert seq["peak"][0] > 5.0 and seq["within"] and syn["within"]
    for p in (seq, syn):
        np.testing.assert_allclose(np.abs(p["u0"]), p["peak"], rtol=1e-12)  # the peak is the t = 0 torque
        assert all(0.01 < b < 0.02 for b in p["bound"])
        # first order: the worst corner lands on |u(0)| + bound
        np.testing.assert_allclose(p["corner_peak"], np.abs(p["u0"]) + np.array(p["bound"]), rtol=2e-4)
    assert seq["bound"][0] == pytest.approx(0.0153, abs=1e-4)


def _synthetic_results(evidence, precision, ours_status="infeasible", ours_J3=-0.91):
    """Just what :func:`paper2.claims` reads: the published designs' facts as measured here."""
    task = lambda J3, J12: dict(J3=J3, **{"J1+J2": J12}, q3_range=[-2.58, -0.92], q4_range=[0.77, 2.49])
    design = lambda status, J3, J12, peaks: dict(status=status, along_task=task(J3, J12), peaks=peaks,
                                                 modulus_deviation=0.0004, modulus_at_3s=0.1003)
    syn = evidence["synergetic"]
    d = {"synergetic": design("feasible", -0.929289, syn["tracking"], syn["peak"]),
         "sequential": design("infeasible", -0.929392, evidence["sequential"]["tracking"],
                              evidence["sequential"]["peak"]),
         "sequential (ours)": design(ours_status, ours_J3, 0.0026, [5.1, 4.9])}
    d["synergetic"]["J3_other_samples"] = -0.928312
    err = dict(max_error=5e-4, max_error_x=5e-4, max_error_y=4e-4)
    return {"scale": 0.01, "designs": d, "index_samples": "paper", "tracking_evidence": evidence,
            "print_precision": precision, "dead_zone": {"none": err, "compensated": err,
                                                        "uncompensated": {**err, "max_error": 2e-3}},
            "lemniscate": dict(status="infeasible", max_error=1e-3, peaks=[26.8, 15.9],
                               along_task=task(-0.9, 0.01)), "table2": None}


@pytest.mark.slow
def test_claims_of_issue_21(evidence, precision):
    """J3 to 2e-5 on Fig. 4's loop; Table 5's J1 + J2 not reproducible from the printed data (with
    the reason); the sequential design feasible within its printed digits; the q3/q4 claim says its
    ranges are Fig. 14's; at a tiny scale an infeasible sequential design of ours decides nothing."""
    rows = {claim: (v, numbers) for claim, v, numbers in paper2.claims(_synthetic_results(evidence, precision))}
    pick = lambda start: next(value for claim, value in rows.items() if claim.startswith(start))
    assert pick("Table 5: the synergetic design gives J3 = -0.929283")[0] == "confirmed"
    assert "-0.928312" in pick("Table 5: the synergetic design gives J3 = -0.929283")[1]
    tracking = pick("Table 5: J1 + J2 = 0.001160")[0]
    assert tracking.startswith("**not reproducible from the printed data** (the peak torques are the t = 0 torques")
    assert pick("Tables 3, 5: the published sequential design keeps |u| <= 5 N m")[0] == "confirmed"
    assert "Fig. 14" in next(claim for claim in rows if claim.startswith("Section 5: -2.62 <= q3"))
    for claim in ("Section 4, our sequential design: better manipulability",
                  "Section 4, our sequential design: tracking worse"):
        assert pick(claim)[0] == "*inconclusive* (our sequential design is not feasible)", claim
    feasible = dict(paper2.claims(_synthetic_results(evidence, precision, "feasible"))[i][:2]
                    for i in range(len(rows)))
    assert feasible["Section 4, our sequential design: better manipulability than the synergetic design"] == \
        "**not confirmed**"  # a feasible design of ours with the worse J3 does decide it
