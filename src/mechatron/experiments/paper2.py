"""Reproduction of seed 001 sections 3.3-5: published designs, sequential design, dead zone, a second path.

What runs (``mechatron reproduce paper2``):

- Tables 3-5: the published synergetic and sequential designs (Table 3) evaluated in our
  model: inertial parameters (Table 4), ``J1 + J2``, ``J3``, ``J`` (Table 5), peak torques,
  unactuated angle ranges;
- the sequential design of section 4, run here: stage 1 maximises the manipulability
  (``J3``) over ``a1..a5`` under Grashof and the bounds, stage 2 minimises the tracking
  error ``J1 + J2`` over the shape ``b, c, d, e`` and the six gains with the lengths fixed,
  under ``|u| <= 5 N m`` (both with scipy's seeded differential evolution, ``R`` seeds, the
  best kept; ``scale`` multiplies the generations);
- Fig. 7: trajectory modulus ``|p - centre|`` of both published designs;
- Figs. 9-11: the synergetic design with no dead zone, the dead zone, and the dead zone
  with its inverse (eq. 28): Cartesian position errors;
- Fig. 14: the synergetic design on a second path (a lemniscate of Gerono of the circle's
  half-width about the same centre, same time law).

Table 2 and Fig. 6 (the hybrid DE + SQP ``G_max`` sweep) need ``mechatron.algorithms.HybridDESQP``;
without it they are reported as not run.

Choices where the paper is silent (also in the summary): stage 1 simulates the closed loop
with the synergetic design's shape and gains (``J3`` of the actual motion; the torque limit
is not imposed there: a kinematic design), stage 2 keeps ``f..k = 0`` (the paper finds
``f, g -> 0``, so ``h..k`` have no effect); the DE ranks feasible by the objective, then
infeasible by constraint distance, then failed (a penalty ladder).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mechatron.experiments.claims import verdict as claim_verdict
from mechatron.io import write_bytes_atomic, write_json_atomic
from mechatron.problems import get_problem

PAPER_TABLE4 = {  # m (kg), lc (m), I (1e-4 kg m^2) of links 1-4
    "synergetic": dict(mass=(0.3609, 0.3493, 0.3149, 0.3971), com_distance=(0.0340, 0.0353, 0.1500, 0.1860),
                       inertia=(10.91, 10.18, 54.56, 87.50)),
    "sequential": dict(mass=(0.3640, 0.3497, 0.3160, 0.3944), com_distance=(0.0334, 0.0360, 0.1510, 0.1835),
                       inertia=(11.07, 10.44, 55.33, 84.81)),
}
PAPER_TABLE5 = {"synergetic": dict(tracking=0.001160, J3=-0.929283, J=-0.928123),
                "sequential": dict(tracking=0.001210, J3=-0.929337, J=-0.928127)}
PAPER_RANGES = {"q3": (-2.62, -0.98), "q4": (0.76, 2.47)}
PAPER_FIG7_DEVIATION = {"synergetic": 0.0003, "sequential": 0.0006}  # m, max |modulus - R|
PAPER_FIG11_SIMULATED_ERROR = 0.5e-3  # m, after 0.5 s, with the inverse
STAGE1_GENERATIONS, STAGE2_GENERATIONS = 100, 300  # at scale 1 (our choice; the paper gives none)
SETTLE = 0.5  # s: errors are compared after the initial transient (paper section 5)
PENALTY_INFEASIBLE, PENALTY_FAILED = 1e3, 1e6


def verdict(ok: bool | None, reason: str = "the data needed is missing") -> str:
    """One claim's table cell, by the shared rule of :mod:`mechatron.experiments.claims`."""
    return claim_verdict(ok, reason if ok is None else "").markdown()


def _check(scale: float, runs: int) -> None:
    if not (isinstance(scale, (int, float)) and np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a number > 0 (1 = our full budget), got {scale!r}")
    if not (isinstance(runs, int) and runs >= 1):
        raise ValueError(f"runs must be an integer >= 1, got {runs!r}")


def generations(full: int, scale: float) -> int:
    return max(2, int(round(full * scale)))


# -- evaluations along the task ------------------------------------------------------------
def evaluate(problem, x) -> dict:
    """Recorded evaluation of one design ``x`` (51,): summary, kinematics and errors along the task."""
    result = problem.simulate(np.asarray(x, dtype=float)[None], record=True)
    kin = problem.task_kinematics(x, result.path[0])
    desired = problem.task_points(result.time)
    centre = np.asarray(problem.options["center"])
    return dict(result=result, summary=problem.trajectory_summary(x, result), kin=kin, desired=desired,
                error=kin["end_effector"] - desired, modulus=np.linalg.norm(kin["end_effector"] - centre, axis=1),
                status=str(result.status[0]), peaks=[float(v) for v in result.max_abs_torque[0]],
                J=float(result.objectives[0, 0]))


def _after(time, values):
    values = np.asarray(values)[np.asarray(time) > SETTLE]
    values = values[np.isfinite(values)]
    return float(np.abs(values).max()) if values.size else None


# -- the sequential design (section 4) --------------------------------------------------------
def _penalised(result, objective):
    """Feasible: the objective; infeasible: 1e3 + constraint distance; failed: 1e6."""
    return np.where(result.status == "failed", PENALTY_FAILED,
                    np.where(result.status == "infeasible", PENALTY_INFEASIBLE + result.constraint_distance,
                             objective))


def sequential_design(scale: float = 1.0, seed: int = 1, problem=None) -> dict:
    """Stages 1 and 2 of section 4 by seeded DE (scipy); returns the 51-vector and stage facts."""
    from scipy.optimize import differential_evolution

    problem = problem or get_problem("five-bar")
    base = problem.reference_designs()["synergetic"]
    xl, xu = problem.xl, problem.xu
    grashof = slice(-5, None)  # the last five static constraints are Grashof (18)
    evaluations = {"stage1": 0, "stage2": 0}

    def stage1(A):  # A (5, S): lengths
        X = np.repeat(base[None], A.shape[1], axis=0)
        X[:, 0:5] = A.T
        r = problem.simulate(X)
        evaluations["stage1"] += len(X)
        static = np.asarray(problem.static_constraints(X))[:, grashof]
        violation = np.maximum(static, 0).sum(axis=1)
        completed = r.failure == ""
        J3 = np.where(completed, r.indices["J3"], 0.0)
        return np.where(~completed, PENALTY_FAILED, np.where(violation > 0, PENALTY_INFEASIBLE + violation, J3))

    one = differential_evolution(stage1, list(zip(xl[0:5], xu[0:5])), maxiter=generations(STAGE1_GENERATIONS, scale),
                                 popsize=15, seed=seed, vectorized=True, updating="deferred", polish=False, tol=0)
    lengths = one.x
    free = np.r_[5:21, 45:51]  # b, c, d, e of links 1-4 and the gains; f..k stay 0
    start = base.copy()
    start[0:5] = lengths
    start[21:45] = 0.0

    def stage2(V):
        X = np.repeat(start[None], V.shape[1], axis=0)
        X[:, free] = V.T
        r = problem.simulate(X)
        evaluations["stage2"] += len(X)
        return _penalised(r, np.nan_to_num(r.indices["J1"] + r.indices["J2"], nan=PENALTY_FAILED))

    two = differential_evolution(stage2, list(zip(xl[free], xu[free])), maxiter=generations(STAGE2_GENERATIONS, scale),
                                 popsize=5, seed=seed, vectorized=True, updating="deferred", polish=False, tol=0)
    x = start.copy()
    x[free] = two.x
    return dict(x=x.tolist(), seed=seed, stage1_J3=float(one.fun), stage2_tracking=float(two.fun),
                stage1_generations=int(one.nit), stage2_generations=int(two.nit), evaluations=evaluations)


def run_sequential(out: Path, scale: float, runs: int) -> dict:
    """Seeds 1..runs of :func:`sequential_design`, each cached in ``OUT/sequential/seed{r}.json``
    (a rerun skips finished seeds; a file of another scale is an error); the best stage-2 result wins."""
    folder = Path(out) / "sequential"
    folder.mkdir(parents=True, exist_ok=True)
    done = []
    for seed in range(1, runs + 1):
        path = folder / f"seed{seed}.json"
        if path.exists():
            stored = json.loads(path.read_text())
            if stored.get("scale") != scale:
                raise ValueError(f"{path} holds a sequential design at scale {stored.get('scale')}, not {scale}; "
                                 "use another --out")
            done.append(stored)
            continue
        record = {"scale": scale, **sequential_design(scale, seed)}
        write_json_atomic(path, record)
        done.append(record)
    return min(done, key=lambda r: r["stage2_tracking"])


# -- analysis -----------------------------------------------------------------------------------
def analyse(out: Path, scale: float = 1.0, runs: int = 1) -> dict:
    """Everything of the module docstring; returns plain data plus ``series`` for the figures."""
    _check(scale, runs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    problem = get_problem("five-bar")
    designs = problem.reference_designs()
    ours_sequential = run_sequential(out, scale, runs)
    results: dict = {"scale": scale, "runs": runs, "designs": {}, "series": {}}
    evaluated = {name: evaluate(problem, x) for name, x in designs.items()}
    evaluated["sequential (ours)"] = evaluate(problem, np.asarray(ours_sequential["x"]))
    t = np.asarray(evaluated["synergetic"]["result"].time)
    R = problem.options["radius"]
    for name, e in evaluated.items():
        x = designs.get(name, np.asarray(ours_sequential["x"]))
        phys = problem.physical_parameters(np.asarray(x)[None])
        results["designs"][name] = dict(
            status=e["status"], J=e["J"], peaks=e["peaks"], along_task=e["summary"],
            inertial=dict(mass=phys["mass"][0].tolist(), com_distance=phys["com_distance"][0].tolist(),
                          com_angle=phys["com_angle"][0].tolist(), inertia_1e4=(phys["inertia"][0] * 1e4).tolist()),
            lengths=np.asarray(x)[0:5].tolist(), gains=np.asarray(x)[45:51].tolist(),
            modulus_at_3s=float(e["modulus"][np.argmin(np.abs(t - 3.0))]),
            modulus_deviation=_after(t, e["modulus"] - R), max_error=_after(t, np.linalg.norm(e["error"], axis=1)))
    results["sequential_run"] = {k: v for k, v in ours_sequential.items() if k != "x"}
    results["series"]["fig7"] = {name: evaluated[name]["modulus"] for name in evaluated}
    # Figs. 9-11: dead zone
    dead = {}
    for mode in ("none", "uncompensated", "compensated"):
        e = evaluate(get_problem("five-bar", dead_zone=mode), designs["synergetic"])
        dead[mode] = e
        results.setdefault("dead_zone", {})[mode] = dict(
            status=e["status"], J=e["J"], peaks=e["peaks"], tracking=e["summary"]["J1+J2"],
            max_error=_after(t, np.linalg.norm(e["error"], axis=1)),
            max_error_x=_after(t, e["error"][:, 0]), max_error_y=_after(t, e["error"][:, 1]))
    results["series"]["fig11"] = {mode: e["error"] for mode, e in dead.items()}
    # Fig. 14: a second path
    lemniscate = get_problem("five-bar", path="lemniscate")
    e = evaluate(lemniscate, designs["synergetic"])
    results["lemniscate"] = dict(status=e["status"], J=e["J"], peaks=e["peaks"], along_task=e["summary"],
                                 max_error=_after(t, np.linalg.norm(e["error"], axis=1)))
    results["series"]["time"] = t
    results["recorded"] = {"fig10": (problem, designs["synergetic"], dead["compensated"]["result"]),
                           "fig14": (lemniscate, designs["synergetic"], e["result"])}
    try:
        from mechatron.algorithms import HybridDESQP  # noqa: F401
        results["hybrid"] = "available (the G_max sweep is not wired into this reproduction yet)"
    except ImportError:
        results["hybrid"] = None
    return results


def claims(results: dict) -> list[tuple[str, str, str]]:
    """``(claim, verdict, our numbers)`` for each claim of sections 3.3-5."""
    d = results["designs"]
    syn, seq, ours = d["synergetic"], d["sequential"], d["sequential (ours)"]
    track = lambda r: r["along_task"]["J1+J2"]
    rows = []
    J3 = syn["along_task"]["J3"]
    rows.append(("Table 5: the synergetic design gives J3 = -0.929283", verdict(abs(J3 + 0.929283) < 2e-3),
                 f"J3 = {J3:.6f}"))
    rows.append(("Table 5: J1 + J2 = 0.001160 for the synergetic design",
                 verdict(abs(track(syn) - 0.001160) < 1e-4),
                 f"J1 + J2 = {track(syn):.6f}; the initial error e(0) = (0.148, 0.236) rad dominates the first 50 ms"))
    rows.append(("Sections 3.2, 5: both torques reach the 5 N m limit without passing it (synergetic)",
                 verdict(all(4.9 < p <= 5.0 for p in syn["peaks"])), f"peaks {syn['peaks'][0]:.4f}, {syn['peaks'][1]:.4f} N m"))
    q3, q4 = syn["along_task"]["q3_range"], syn["along_task"]["q4_range"]
    close = all(abs(a - b) < 0.1 for a, b in zip(q3 + q4, PAPER_RANGES["q3"] + PAPER_RANGES["q4"]))
    rows.append(("Section 5: -2.62 <= q3 <= -0.98, 0.76 <= q4 <= 2.47 rad (no singularity)", verdict(close),
                 f"q3 in [{q3[0]:.3f}, {q3[1]:.3f}], q4 in [{q4[0]:.3f}, {q4[1]:.3f}]"))
    rows.append(("Table 5: the published sequential design tracks worse than the synergetic one",
                 verdict(track(seq) > track(syn)), f"{track(seq):.6f} vs {track(syn):.6f}"))
    rows.append(("Table 5: the published sequential design has the better manipulability (J3)",
                 verdict(seq["along_task"]["J3"] < syn["along_task"]["J3"]),
                 f"{seq['along_task']['J3']:.6f} vs {J3:.6f}"))
    ok_ours = ours["status"] == "feasible"
    rows.append(("Section 4, our sequential design: tracking worse than the synergetic design",
                 verdict(track(ours) > track(syn)) if ok_ours and track(ours) is not None
                 else verdict(None, "our sequential design is not feasible"),
                 f"ours {track(ours) if track(ours) is None else format(track(ours), '.6f')} ({ours['status']}) "
                 f"vs {track(syn):.6f}, at scale {results['scale']}"))
    rows.append(("Section 4, our sequential design: better manipulability than the synergetic design",
                 verdict(ours["along_task"]["J3"] is not None and ours["along_task"]["J3"] < J3),
                 f"ours J3 = {_fmt(ours['along_task']['J3'])} ({ours['status']})"))
    dev_syn, dev_seq = syn["modulus_deviation"], seq["modulus_deviation"]
    rows.append(("Fig. 7: the synergetic design halves the largest modulus deviation (0.0003 vs 0.0006 m)",
                 verdict(dev_syn < dev_seq), f"after {SETTLE} s: {dev_syn:.5f} vs {dev_seq:.5f} m; at 3 s "
                 f"{syn['modulus_at_3s']:.5f} vs {seq['modulus_at_3s']:.5f} m"))
    dz = results["dead_zone"]
    rows.append(("Fig. 11: the inverse of the dead zone reduces the Cartesian errors",
                 verdict(dz["compensated"]["max_error"] < dz["uncompensated"]["max_error"]),
                 f"after {SETTLE} s: {dz['compensated']['max_error']:.2e} (with) vs "
                 f"{dz['uncompensated']['max_error']:.2e} m (without); none {dz['none']['max_error']:.2e} m"))
    rows.append(("Fig. 11: simulated errors after 0.5 s are around +-0.5e-3 m",
                 verdict(max(dz["compensated"]["max_error_x"], dz["compensated"]["max_error_y"]) < 1e-3),
                 f"x {dz['compensated']['max_error_x']:.2e}, y {dz['compensated']['max_error_y']:.2e} m"))
    lem = results["lemniscate"]
    rows.append(("Fig. 14: the synergetic design also tracks another path (a lemniscate here)",
                 verdict(lem["status"] != "failed" and lem["max_error"] is not None and lem["max_error"] < 2e-3),
                 f"{lem['status']}, max error after {SETTLE} s {_fmt(lem['max_error'], 3)} m, peaks "
                 f"{lem['peaks'][0]:.3f}, {lem['peaks'][1]:.3f} N m (the lemniscate starts at the centre, "
                 "0.1 m from x(0)'s end effector: the limit is not part of this claim)"))
    rows.append(("Table 2 / Fig. 6: the hybrid ends better than DE alone (G_max sweep)",
                 verdict(None, "the G_max sweep is not run by this command yet"),
                 "not run: mechatron.algorithms.HybridDESQP is not on this branch" if results["hybrid"] is None
                 else results["hybrid"]))
    return rows


def _fmt(v, digits=6):
    return "—" if v is None else f"{v:.{digits}g}"


def write_report(results: dict, out: Path, command: str, figures: dict[str, str]) -> Path:
    """``summary.md``, ``results.json`` and ``table3_5.csv`` under ``out``."""
    out = Path(out)
    d = results["designs"]
    lines = ["# Reproduction of seed 001 (5R parallel robot), sections 3.3-5", "",
             f"Command: `{command}`", "",
             f"Budget: scale {results['scale']}, {results['runs']} sequential-design seed(s); best sequential run "
             f"(seed {results['sequential_run']['seed']}): {sum(results['sequential_run']['evaluations'].values()):,} "
             "evaluations "
             f"({results['sequential_run']['stage1_generations']} + {results['sequential_run']['stage2_generations']}"
             " DE generations).", "",
             "## Claims", "", "| claim | verdict | ours |", "|---|---|---|"]
    lines += [f"| {c} | {v} | {n} |" for c, v, n in claims(results)]
    lines += ["", "## Table 5 (and Table 3's designs in our model)", "",
              "| design | status | J1 + J2 | paper | J3 | paper | J | paper | peak u1, u2 (N m) |", "|---|---|---|---|---|---|---|---|---|"]
    csv = ["design,status,J1+J2,J3,J,peak_u1,peak_u2,q3_min,q3_max,q4_min,q4_max"]
    for name, r in d.items():
        a = r["along_task"]
        p = PAPER_TABLE5.get(name, {})
        lines.append(f"| {name} | {r['status']} | {_fmt(a['J1+J2'])} | {_fmt(p.get('tracking'))} | {_fmt(a['J3'])} | "
                     f"{_fmt(p.get('J3'))} | {_fmt(r['J'])} | {_fmt(p.get('J'))} | {r['peaks'][0]:.4f}, {r['peaks'][1]:.4f} |")
        q3, q4 = a["q3_range"] or [None, None], a["q4_range"] or [None, None]
        csv.append(",".join(str(v) for v in (name, r["status"], a["J1+J2"], a["J3"], r["J"], *r["peaks"], *q3, *q4)))
    lines += ["", "## Table 4: inertial parameters (ours / paper)", "",
              "| design | link | m (kg) | lc (m) | I (1e-4 kg m^2) |", "|---|---|---|---|---|"]
    for name in ("synergetic", "sequential"):
        ours, paper = d[name]["inertial"], PAPER_TABLE4[name]
        for l in range(4):
            lines.append(f"| {name} | {l + 1} | {ours['mass'][l]:.4f} / {paper['mass'][l]} | "
                         f"{ours['com_distance'][l]:.4f} / {paper['com_distance'][l]} | "
                         f"{ours['inertia_1e4'][l]:.2f} / {paper['inertia'][l]} |")
    seq = d["sequential (ours)"]
    lines += ["", "## Our sequential design (section 4)", "",
              f"lengths a1..a5 = {', '.join(f'{v:.4f}' for v in seq['lengths'])} m (paper 0.1361, 0.1361, 0.3414, "
              "0.3569, 0.3569); gains " + ", ".join(f"{v:.4g}" for v in seq["gains"]) + ".",
              f"Stage 1 best J3 {results['sequential_run']['stage1_J3']:.6f}; stage 2 best J1 + J2 "
              f"{results['sequential_run']['stage2_tracking']:.6g}.", "",
              "## Dead zone (Figs. 9-11), synergetic design", "", "| actuator | status | J1 + J2 | max |e| after 0.5 s (m) | peaks (N m) |",
              "|---|---|---|---|---|"]
    for mode, r in results["dead_zone"].items():
        lines.append(f"| {mode} | {r['status']} | {_fmt(r['tracking'])} | {_fmt(r['max_error'], 3)} | "
                     f"{r['peaks'][0]:.3f}, {r['peaks'][1]:.3f} |")
    lem = results["lemniscate"]["along_task"]
    lines += ["", "## Fig. 14: second path", "",
              "A lemniscate of Gerono, `(cx + R sin s, cy + R sin s cos s)`, R = 0.1 m about (0.15, 0.30) m, "
              f"s = pi t / 2 (our choice: the paper's second path is not given). q3 in {[round(v, 3) for v in lem['q3_range'] or []]}, "
              f"q4 in {[round(v, 3) for v in lem['q4_range'] or []]} rad, J1 + J2 = {_fmt(lem['J1+J2'])}.", "",
              "## Choices", "", "- Errors and modulus deviations are compared after 0.5 s (the start is off the "
              "path: x(0) is not the IK of the first point).",
              "- Stage 1 simulates the closed loop with the synergetic shape and gains; stage 2 keeps f..k = 0; "
              "both by scipy's differential evolution (seeded, vectorised, no polish), feasible < infeasible "
              "(1e3 + distance) < failed (1e6).", "", "## Figures", ""]
    lines += [f"- {label}: ![]({name})" for label, name in figures.items()]
    path = out / "summary.md"
    write_bytes_atomic(path, ("\n".join(lines) + "\n").encode())
    write_bytes_atomic(out / "table3_5.csv", ("\n".join(csv) + "\n").encode())
    plain = {k: v for k, v in results.items() if k not in ("series", "recorded")}
    write_json_atomic(out / "results.json", json.loads(json.dumps(plain, default=float)))
    return path
