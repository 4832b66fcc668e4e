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

- Table 2: the hybrid DE + SQP for each of the paper's ``G_max`` (100 ... 7200), scaled to
  ``G = max(2, round(G_max scale))`` generations of ``NP`` members (paper: 100), SLSQP at most
  50 iterations, ``ftol`` 1e-10, seeds ``1..R``, each a resumable run in
  ``OUT/table2/gmax_G_seedR``; DE alone for the same seeds against each of them: with the
  simulations the hybrid spent (``de_evals_G_seedR``) and for the hybrid's wall time at DE's
  measured evaluations/s (``de_time_G_seedR``);
- Fig. 6: mean J and mean violated constraints per generation of the largest ``G`` run
  (seed 1), the first all-feasible generation marked.

Table 2's claims (hybrid better than DE alone, FE > FNE once all members are feasible, a
larger ``G_max`` not always better, SQP from an infeasible start diverging) go through
:mod:`mechatron.experiments.claims` and need at least 2 seeds.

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

from mechatron.experiments.claims import Verdict, not_reproducible
from mechatron.experiments.claims import verdict as claim_verdict
from mechatron.experiments.host import host_info, host_line
from mechatron.io import read_json_file, write_bytes_atomic, write_json_atomic
from mechatron.problems import get_problem
from mechatron.experiments.paper2_table2 import (  # noqa: F401  (Table 2's names, re-exported)
    _fmt, _check, generations, TABLE2_GMAX, TABLE2_POP_SIZE, TABLE2_SQP, PAPER_TABLE2,
    PAPER_ALL_FEASIBLE_GENERATION, parse_gmax, hybrid_run_config, de_run_config, _check_table2,
    table2_sweep, _run_dir, planned_table2, _stored_or, run_table2, _number, _simulated_J, _HYBRID_INTS,
    _HYBRID_NUMBERS, _hybrid_history, _is_count, _is_real, read_hybrid_run, analyse_table2, fig6_series,
    _per_seed, _better, table2_claims, table2_rows, _LETTER, table2_markdown
)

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


# -- Table 5's J1 + J2 against what the printed data allow (issue 21) --------------------------
LIGHT_LINK_SCALES = (1.0, 0.1, 0.01)  # multipliers of every link's mass and inertia
FLOOR_MARGIN = 0.05  # a published J1 + J2 within 5 % of its light-link floor asks for massless links


def tracking_evidence(problem=None, designs=None, scales=LIGHT_LINK_SCALES) -> dict:
    """What bounds Table 5's ``J1 + J2`` in our model, per published design (issue 21, point 2).

    Returns per design: ``t0_torque`` (2,) N m, ``kp e(0) + kd dr(0)`` (the PID at t = 0, where
    ``int e = 0`` and ``dq = 0``), ``peak`` (2,) the simulated peak torques, ``floor`` rad^2 s,
    ``sum_j e_j(0)^2 kd_j / (2 kp_j)`` (the limit of ``J1 + J2`` as the links' masses and inertias
    go to zero: then ``u = 0``, so ``kd e' + kp e + ki int e = 0`` and ``int_0^inf e^2 dt =
    e(0)^2 kd / (2 kp)`` whatever ``ki`` and the reference), ``light`` {scale: J1 + J2} with every
    mass and inertia multiplied by ``scale`` (dt shrunk with it, ``5 ms x scale``, for the stiffer
    loop), ``paper`` (Table 5) and ``paper_over_floor``; and ``ratio`` sequential / synergetic of
    ours, the floors and the paper's.
    """
    problem = problem or get_problem("five-bar")
    designs = designs or problem.reference_designs()
    from mechatron.plants import five_bar as plant

    out: dict = {}
    for name in ("synergetic", "sequential"):
        x = np.asarray(designs[name], dtype=float)
        theta = problem.design_map(x[None])[0]
        r, dr = np.empty(2), np.empty(2)
        if not plant.reference_kernel(theta, 0.0, r, dr):
            raise ValueError(f"{name}: the reference's first point is out of reach")
        e0 = r - np.asarray(problem.settings.initial_state[:2])
        kp, kd = x[45:51][[0, 3]], x[45:51][[2, 5]]
        phys = problem.physical_parameters(x[None])
        light = {}
        for scale in scales:
            dt = problem.settings.dt * min(1.0, scale)
            scaled = get_problem("five-bar", dt=dt, index_samples=problem.index_samples)
            res = scaled.simulate_physical(**{**phys, "mass": phys["mass"] * scale, "inertia": phys["inertia"] * scale})
            light[scale] = float(res.indices["J1"][0] + res.indices["J2"][0])
        result = problem.simulate(x[None])
        floor = float(np.sum(e0 ** 2 * kd / (2 * kp)))
        out[name] = dict(e0=e0.tolist(), t0_torque=(kp * e0 + kd * dr).tolist(),
                         peak=result.max_abs_torque[0].tolist(),
                         tracking=float(result.indices["J1"][0] + result.indices["J2"][0]), floor=floor, light=light,
                         paper=PAPER_TABLE5[name]["tracking"], paper_over_floor=PAPER_TABLE5[name]["tracking"] / floor)
    syn, seq = out["synergetic"], out["sequential"]
    out["ratio"] = dict(ours=seq["tracking"] / syn["tracking"], floor=seq["floor"] / syn["floor"],
                        paper=seq["paper"] / syn["paper"])
    return out


def tracking_verdict(ours: float, evidence: dict) -> Verdict:
    """Table 5's synergetic ``J1 + J2 = 0.001160``: confirmed within 1e-4; else *not reproducible
    from the printed data* where the evidence shows it (the peak torques are the t = 0 torques and the
    paper's sequential value sits within :data:`FLOOR_MARGIN` of its light-link floor), else not
    confirmed."""
    if abs(ours - PAPER_TABLE5["synergetic"]["tracking"]) < 1e-4:
        return claim_verdict(True)
    syn, seq, ratio = evidence["synergetic"], evidence["sequential"], evidence["ratio"]
    at_t0 = all(np.allclose(np.abs(e["t0_torque"]), e["peak"], rtol=1e-9) for e in (syn, seq))
    if not (at_t0 and seq["paper_over_floor"] < 1 + FLOOR_MARGIN):
        return claim_verdict(False)
    return not_reproducible(
        f"the peak torques are the t = 0 torques kp e(0) + kd dr(0) (synergetic {syn['peak'][0]:.4f}, "
        f"{syn['peak'][1]:.4f} N m), fixed by the printed gains, x(0) and the path's start; as the links' masses and inertias go "
        f"to zero J1 + J2 falls to sum e0^2 kd / (2 kp) = {syn['floor']:.6f} (synergetic), {seq['floor']:.6f} "
        f"(sequential) (ours at 1/100 of the inertias: {syn['light'][min(syn['light'])]:.6f}, "
        f"{seq['light'][min(seq['light'])]:.6f}), and the paper's sequential {seq['paper']:.6f} is "
        f"{seq['paper_over_floor']:.3f} x its floor: massless links; sequential / synergetic is "
        f"{ratio['ours']:.3f} ours, {ratio['floor']:.3f} at the floors, {ratio['paper']:.3f} in the paper")


# -- feasibility within the printed digits (issue 21, point 3) ---------------------------------
TABLE3_PRINTED = {"synergetic": (0, 1, 2, 3, 4, 5, 6, 45, 46, 47, 48, 49, 50),
                  "sequential": (0, 1, 2, 3, 4, 5, 45, 46, 47, 48, 49, 50)}
"""Design-vector indices Table 3 prints a number for (a1..a5, b1, b2 where not a minimum, the gains);
every one with 4 decimals."""
TABLE3_DECIMALS = 4


def print_precision(problem=None, designs=None) -> dict:
    """How far the printed digits of Table 3 let a published design's t = 0 torques move.

    Each printed number stands for any value within half a unit of its last digit (``h = 5e-5``
    for Table 3's 4 decimals). The peak torque of a published design is its t = 0 torque
    ``u(0) = kp e(0) + kd dr(0)`` (:meth:`FiveBar.initial_torque`), smooth in the lengths and
    gains, so the first-order bound is ``sum_i |du_j(0)/dx_i| h`` over the printed ``x_i``
    (central differences, step ``1e-4 h``). Checked by simulating the worst corner per motor
    (each printed ``x_i`` moved by ``h`` along the sign of its derivative, then rounded back to
    the box): ``corner_peak``. Returns per design ``u0`` (2,), ``bound`` (2,), ``corner_peak``
    (2,), ``peak`` (2,) and ``within`` (True where ``|u_j(0)| - bound_j <= limit`` for both motors:
    feasible within the printed precision).
    """
    problem = problem or get_problem("five-bar")
    designs = designs or problem.reference_designs()
    h = 0.5 * 10.0 ** -TABLE3_DECIMALS
    limit = float(problem.settings.input_limit[0])
    out = {}
    for name, printed in TABLE3_PRINTED.items():
        x = np.asarray(designs[name], dtype=float)
        step = 1e-4 * h
        plus = np.repeat(x[None], len(printed), axis=0)
        minus = plus.copy()
        plus[np.arange(len(printed)), printed] += step
        minus[np.arange(len(printed)), printed] -= step
        grad = (problem.initial_torque(plus) - problem.initial_torque(minus)) / (2 * step)  # (n_printed, 2)
        u0 = problem.initial_torque(x[None])[0]
        bound = np.abs(grad).sum(axis=0) * h
        corners = np.repeat(x[None], 2, axis=0)
        for j in range(2):
            corners[j, list(printed)] += h * np.sign(grad[:, j] * np.sign(u0[j]))
        corners = np.clip(corners, problem.xl, problem.xu)
        sims = problem.simulate(np.concatenate([x[None], corners]))
        out[name] = dict(u0=u0.tolist(), bound=bound.tolist(), peak=sims.max_abs_torque[0].tolist(),
                         corner_peak=[float(sims.max_abs_torque[1 + j, j]) for j in range(2)],
                         within=bool(np.all(np.abs(u0) - bound <= limit)), limit=limit, half_unit=h)
    return out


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
            stored = read_json_file(path, "a sequential design of mechatron reproduce paper2", 1 << 20)
            if not isinstance(stored, dict) or not isinstance(stored.get("stage2_tracking"), (int, float)):
                raise ValueError(f"{path} is not a sequential design record (no 'stage2_tracking'); delete it to "
                                 f"compute it again")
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
def analyse(out: Path, scale: float = 1.0, runs: int = 1, table2_scale: float | None = None,
            table2_runs: int | None = None, table2_gmax=TABLE2_GMAX, table2_pop_size: int = TABLE2_POP_SIZE) -> dict:
    """Everything of the module docstring; returns plain data plus ``series`` for the figures.

    Table 2 reads the finished runs of :func:`planned_table2` (``table2_scale`` and
    ``table2_runs`` default to ``scale`` and ``runs``; run them first with :func:`run_table2`);
    an empty ``table2_gmax`` leaves it out.
    """
    _check(scale, runs)
    table2_scale = scale if table2_scale is None else table2_scale
    table2_runs = runs if table2_runs is None else table2_runs
    _check_table2(table2_scale, table2_runs, table2_gmax, table2_pop_size)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    problem = get_problem("five-bar")
    designs = problem.reference_designs()
    ours_sequential = run_sequential(out, scale, runs)
    results: dict = {"host": host_info(), "scale": scale, "runs": runs, "designs": {}, "series": {}}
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
    results["tracking_evidence"] = tracking_evidence(problem, designs)
    results["print_precision"] = print_precision(problem, designs)
    last = {name: float(e["kin"]["manipulability"][-1]) for name, e in evaluated.items()}
    for name, value in last.items():  # J3 on the other reading of the sum: one sample more or less
        sign = 1.0 if problem.index_samples == "paper" else -1.0
        results["designs"][name]["J3_other_samples"] = (
            results["designs"][name]["along_task"]["J3"] + sign * 2.0 / problem.settings.final_time
            * problem.settings.dt * value if results["designs"][name]["along_task"]["J3"] is not None else None)
    results["index_samples"] = problem.index_samples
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
    results["table2"] = analyse_table2(out, table2_scale, table2_runs, table2_gmax, table2_pop_size) \
        if table2_gmax else None
    results["series"]["fig6"] = fig6_series(results["table2"]) if results["table2"] else None
    return results


def claims(results: dict) -> list[tuple[str, str, str]]:
    """``(claim, verdict, our numbers)`` for each claim of sections 3.3-5."""
    d = results["designs"]
    syn, seq, ours = d["synergetic"], d["sequential"], d["sequential (ours)"]
    track = lambda r: r["along_task"]["J1+J2"]
    rows = []
    J3 = syn["along_task"]["J3"]
    samples = {"paper": "Fig. 4's n + 1 samples", "n": "the left sum of n samples"}
    here = results.get("index_samples", "paper")
    other = "n" if here == "paper" else "paper"
    rows.append(("Table 5: the synergetic design gives J3 = -0.929283 (to 2e-5)", verdict(abs(J3 + 0.929283) < 2e-5),
                 f"J3 = {J3:.6f} ({samples[here]}; {samples[other]}: {_fmt(syn.get('J3_other_samples'))})"))
    evidence = results.get("tracking_evidence")
    rows.append(("Table 5: J1 + J2 = 0.001160 for the synergetic design",
                 tracking_verdict(track(syn), evidence).markdown() if evidence else
                 verdict(abs(track(syn) - 0.001160) < 1e-4),
                 f"J1 + J2 = {track(syn):.6f}; the initial error e(0) = (0.148, 0.236) rad dominates the first 50 ms"))
    rows.append(("Sections 3.2, 5: both torques reach the 5 N m limit without passing it (synergetic)",
                 verdict(all(4.9 < p <= 5.0 for p in syn["peaks"])), f"peaks {syn['peaks'][0]:.4f}, {syn['peaks'][1]:.4f} N m"))
    precision = results.get("print_precision")
    if precision:
        pp = precision["sequential"]
        rows.append(("Tables 3, 5: the published sequential design keeps |u| <= 5 N m (within the precision of "
                     "Table 3's printed digits)", verdict(pp["within"]),
                     f"peaks {seq['peaks'][0]:.4f}, {seq['peaks'][1]:.4f} N m (the t = 0 torques); Table 3's 4 "
                     f"decimals (+-{pp['half_unit']:g}) move u(0) by up to +-{pp['bound'][0]:.4f}, "
                     f"+-{pp['bound'][1]:.4f} N m (first-order bound; worst corners simulated: "
                     f"{pp['corner_peak'][0]:.4f}, {pp['corner_peak'][1]:.4f} N m); synergetic +-"
                     f"{precision['synergetic']['bound'][0]:.4f}, +-{precision['synergetic']['bound'][1]:.4f} N m"))
    q3, q4 = syn["along_task"]["q3_range"], syn["along_task"]["q4_range"]
    close = all(abs(a - b) < 0.1 for a, b in zip(q3 + q4, PAPER_RANGES["q3"] + PAPER_RANGES["q4"]))
    lem_task = results["lemniscate"]["along_task"]
    lq3, lq4 = lem_task["q3_range"] or [np.nan] * 2, lem_task["q4_range"] or [np.nan] * 2
    rows.append(("Section 5: -2.62 <= q3 <= -0.98, 0.76 <= q4 <= 2.47 rad (no singularity); the paper gives these "
                 "ranges \"as it is observed in Fig. 14\", its second path (not printed), and we compare them with "
                 "the circle's", verdict(close),
                 f"circle: q3 in [{q3[0]:.3f}, {q3[1]:.3f}], q4 in [{q4[0]:.3f}, {q4[1]:.3f}]; our lemniscate: q3 in "
                 f"[{lq3[0]:.3f}, {lq3[1]:.3f}], q4 in [{lq4[0]:.3f}, {lq4[1]:.3f}]"))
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
                 verdict(ours["along_task"]["J3"] < J3) if ok_ours and ours["along_task"]["J3"] is not None
                 else verdict(None, "our sequential design is not feasible"),
                 f"ours J3 = {_fmt(ours['along_task']['J3'])} ({ours['status']}), at scale {results['scale']}"))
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
    t = results.get("table2")
    if t and t["hybrid"]:
        rows += [(claim, v.markdown(), numbers) for claim, v, numbers in table2_claims(t)]
        largest = t["hybrid"].get(t["largest"], {})
        reached = [r["status"] == "feasible" and r["J"] is not None and r["J"] <= syn["J"] for r in largest.values()]
        rows.append((f"Table 2: the hybrid's J* at the largest G_max (ours {t['largest']}) is at least as good as the "
                     f"published synergetic design in our model (J = {syn['J']:.6f}), on every seed",
                     verdict(all(reached) if len(reached) >= 2 else None, f"{len(reached)} seed(s); the rule needs 2"),
                     ", ".join(f"seed {s}: {_fmt(r['J'])} ({r['status']})"
                               for s, r in sorted(largest.items(), key=lambda kv: int(kv[0])))))
    else:
        rows.append(("Table 2 / Fig. 6: the hybrid ends better than DE alone (G_max sweep)",
                     verdict(None, "the G_max sweep was not run (--table2-gmax none)"), "not run"))
    return rows




def _table2_report(t: dict | None, fig6: dict | None, out: Path) -> list[str]:
    """The summary's Table 2 section (and ``table2.csv`` under ``out``)."""
    if not t:
        return []
    lines, csv_text = table2_markdown(t)
    write_bytes_atomic(Path(out) / "table2.csv", csv_text.encode())
    head = ["## Table 2: the hybrid's G_max sweep (ours beside the paper's)", "",
            f"Scale {t['scale']} of the paper's generations (G = max(2, round(G_max scale))), NP = {t['pop_size']}, "
            f"seeds 1..{t['runs']}; SQP: SLSQP, at most {TABLE2_SQP['sqp_max_iter']} iterations, ftol "
            f"{TABLE2_SQP['sqp_tol']:g}, exact (complex-step) gradients, each costing 32 simulations. Times are wall "
            "seconds on this machine (shared), the paper's hours. FE/FNE: simulations completed/failed (a singular or "
            "unassemblable pose, the paper's flag) in the DE phase (cumulative, initial population included) and in "
            "the SQP (gradients included); NS: designs ranked without a simulation (non-physical: they break the box "
            "or the dependent h..k bounds; the paper simulates every design, so its FE + FNE = NP (G + 1), ours "
            "FE + FNE + NS). J at G_max: the "
            "best member's J (— when that design is not simulated: it breaks the dependent bounds), F/U its "
            "feasibility; J*: the final best (F/U/failed), Div. when the SQP started infeasible and stayed so.", ""]
    records = [r for kind in ("hybrid", "de_evals", "de_time") for rs in t[kind].values() for r in rs.values()]
    trunks = list((t.get("trunks") or {}).values())
    head += [f"Budget: {len(records)} runs forked from {len(trunks)} DE trajectories (one per seed), "
             f"{sum(r['own_evaluations'] for r in records) + sum(r['evaluations'] for r in trunks):,} simulations, "
             f"{sum(r['own_seconds'] for r in records) + sum(r['seconds'] for r in trunks):,.0f} s of wall time "
             "(computed: the trajectories and what each fork ran beyond its generation G; a fork's own figures "
             "above include its trajectory's up to G; a 2-core machine).", ""]
    if t["missing"]:
        head += [f"Not finished (rerun the command): {', '.join(t['missing'])}.", ""]
    lines = head + lines + [""]
    de_lines = ["DE alone, same seeds, against each hybrid run: (a) as many simulations as the hybrid spent (DE "
                "phase + SQP, gradients included; rounded up to whole generations), (b) a budget of the hybrid's "
                "wall time times the evaluations/s measured in run (a) (wall times on a shared machine: noisy).", "",
                "| G (ours) | seed | hybrid J* | simulations | s | DE (a) J | simulations | s | DE (b) J | simulations | s |",
                "|---|---|---|---|---|---|---|---|---|---|---|"]
    for G in sorted(t["hybrid"], key=int):
        for s in sorted(t["hybrid"][G], key=int):
            cells = []
            for r in (t["hybrid"][G][s], t["de_evals"].get(G, {}).get(s), t["de_time"].get(G, {}).get(s)):
                cells += ["—"] * 3 if r is None else [f"{_fmt(r['J'])} ({_LETTER[r['status']]})",
                                                      f"{r['evaluations']:,}", f"{r['seconds']:.1f}"]
            de_lines.append(f"| {G} | {s} | " + " | ".join(cells) + " |")
    lines += de_lines + [""]
    if fig6 is not None:
        k = fig6["all_feasible"]
        lines += [f"Fig. 6 (G_max {fig6['G']}, seed {fig6['seed']}): every member is feasible from generation "
                  f"{k if k is not None else '— (never, within this run)'} on (paper: "
                  f"{PAPER_ALL_FEASIBLE_GENERATION} of 1600, NP 100). Mean J is over the members that were simulated "
                  "(infeasible ones included), the mean violated constraints over all members.", ""]
    return lines


def write_report(results: dict, out: Path, command: str, figures: dict[str, str]) -> Path:
    """``summary.md``, ``results.json``, ``table3_5.csv`` and (with the sweep) ``table2.csv`` under ``out``."""
    out = Path(out)
    d = results["designs"]
    lines = ["# Reproduction of seed 001 (5R parallel robot), sections 3.3-5", "",
             f"Command: `{command}`", "", host_line(results.get("host")), "",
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
    precision = results.get("print_precision") or {}
    for name, r in d.items():
        a = r["along_task"]
        p = PAPER_TABLE5.get(name, {})
        status = r["status"]
        if status == "infeasible" and precision.get(name, {}).get("within"):
            status += f" as printed, feasible within the printed digits (u(0) +-{max(precision[name]['bound']):.4f} N m)"
        lines.append(f"| {name} | {status} | {_fmt(a['J1+J2'])} | {_fmt(p.get('tracking'))} | {_fmt(a['J3'])} | "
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
              "(1e3 + distance) < failed (1e6).", ""]
    lines += _table2_report(results.get("table2"), results["series"].get("fig6"), out)
    lines += ["## Figures", ""]
    lines += [f"- {label}: ![]({name})" for label, name in figures.items()]
    path = out / "summary.md"
    write_bytes_atomic(path, ("\n".join(lines) + "\n").encode())
    write_bytes_atomic(out / "table3_5.csv", ("\n".join(csv) + "\n").encode())
    plain = {k: v for k, v in results.items() if k not in ("series", "recorded", "table2")}
    if results.get("table2"):
        t = results["table2"]
        strip = lambda r: {k: v for k, v in r.items() if k != "history"}
        plain["table2"] = {**t, "hybrid": {G: {s: strip(r) for s, r in rs.items()} for G, rs in t["hybrid"].items()},
                           **{kind: {G: {s: strip(r) for s, r in rs.items()} for G, rs in t[kind].items()}
                              for kind in ("de_evals", "de_time")}}
    write_json_atomic(out / "results.json", json.loads(json.dumps(plain, default=float)))
    return path
