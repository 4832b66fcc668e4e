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

from mechatron.experiments.claims import CONFIRMED, NOT_CONFIRMED, Verdict, compare, not_reproducible
from mechatron.experiments.claims import verdict as claim_verdict
from mechatron.experiments.host import host_info, host_line
from mechatron.experiments.paper1 import run_one
from mechatron.experiments.runner import RunConfig, RunFileError, read_best, read_history, read_run_info
from mechatron.io import read_json_file, short_repr, write_bytes_atomic, write_json_atomic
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


# -- Table 2 and Fig. 6: the hybrid's G_max sweep, and DE alone ---------------------------------
TABLE2_GMAX = (100, 200, 300, 400, 500, 600, 700, 800, 900, 1000, 1500, 1600, 1800, 3000, 7200)
TABLE2_POP_SIZE = 100  # NP of section 3.3
TABLE2_SQP = {"sqp_max_iter": 50, "sqp_tol": 1e-10}  # IterMax, TolFun of section 3.3
# G_max: DE hours, FE, FNE, J at G_max, feasible; SQP hours, iterations, J*, FE, FNE (None: "Div.")
PAPER_TABLE2 = {
    100: (0.4694, 3240, 6860, -0.4876, False, None), 200: (1.1028, 8199, 11901, -0.4715, False, None),
    300: (1.8460, 14090, 16010, -0.8711, False, None), 400: (2.6175, 2050, 19600, -0.7778, False, None),
    500: (3.4058, 26934, 23166, -0.8665, True, (0.3690, 43, -0.9000, 2670, 2)),
    600: (4.3645, 35834, 24266, -0.8897, True, (0.4973, 49, -0.9129, 2678, 3)),
    700: (5.3792, 45745, 24355, -0.8995, True, (0.1017, 12, -0.9146, 2657, 1)),
    800: (6.3991, 55668, 24432, -0.9072, True, (0.3073, 44, -0.9177, 2662, 0)),
    900: (7.4160, 65620, 24480, -0.9100, True, (0.2489, 50, -0.9179, 2675, 0)),
    1000: (8.4314, 75560, 24540, -0.9121, True, (0.2532, 50, -0.9178, 2684, 0)),
    1500: (13.5192, 125498, 24602, -0.9169, True, (0.2616, 50, -0.9179, 2703, 4)),
    1600: (14.5372, 135494, 24606, -0.9172, True, (0.2517, 50, -0.9281, 2684, 0)),  # FNE printed "2,4606"
    1800: (16.5728, 155487, 24621, -0.9176, True, (0.2503, 50, -0.9281, 2663, 0)),  # FNE printed "2,4621"
    3000: (28.7524, 275431, 24669, -0.9181, True, (0.2614, 50, -0.9281, 2670, 0)),
    7200: (71.2626, 695280, 24820, -0.9181, True, (0.3199, 50, -0.9281, 3037, 25)),
}
PAPER_ALL_FEASIBLE_GENERATION = 479  # Fig. 6's dashed line


def parse_gmax(text: str) -> tuple[int, ...]:
    """``"100,500,1600"`` -> (100, 500, 1600); ``"all"``: the paper's list; ``"none"``: ()."""
    text = str(text).strip().lower()
    if text == "all":
        return TABLE2_GMAX
    if text in ("none", ""):
        return ()
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"table2 G_max list must be comma-separated integers >= 1, 'all' or 'none', got {text!r}") \
            from None
    if any(v < 1 for v in values):
        raise ValueError(f"table2 G_max values must be integers >= 1, got {text!r}")
    return tuple(sorted(set(values)))


def hybrid_run_config(generations_: int, seed: int, pop_size: int = TABLE2_POP_SIZE) -> RunConfig:
    """The hybrid with ``G_max = generations_`` (budget ``NP (G + 1)``: the DE phase) and section 3.3's SQP."""
    return RunConfig(problem="five-bar", algorithm="hybrid", algorithm_options={"pop_size": pop_size, **TABLE2_SQP},
                     evaluations=pop_size * (generations_ + 1), seed=seed)


def de_run_config(evaluations: int, seed: int, pop_size: int = TABLE2_POP_SIZE) -> RunConfig:
    """DE alone (same NP, F, CR, selection) for ``evaluations`` (rounded up to whole generations)."""
    return RunConfig(problem="five-bar", algorithm="de", algorithm_options={"pop_size": pop_size},
                     evaluations=max(int(evaluations), 2 * pop_size), seed=seed)


def _check_table2(scale: float, runs: int, gmax, pop_size: int) -> tuple[int, ...]:
    _check(scale, runs)
    if not (isinstance(pop_size, int) and pop_size >= 4):
        raise ValueError(f"table2 pop_size must be an integer >= 4 (rand/1 needs 4 members), got {pop_size!r}")
    gmax = tuple(gmax)
    if any(not isinstance(g, int) or g < 1 for g in gmax):
        raise ValueError(f"table2 G_max values must be integers >= 1, got {gmax!r}")
    return tuple(sorted(set(gmax)))


def table2_sweep(scale: float, gmax=TABLE2_GMAX) -> dict[int, list[int]]:
    """Our generations -> the paper's G_max values mapped to them (``generations(G, scale)``; ties merge)."""
    sweep: dict[int, list[int]] = {}
    for g in sorted(set(gmax)):
        sweep.setdefault(generations(g, scale), []).append(g)
    return dict(sorted(sweep.items()))


def _run_dir(out: Path, name: str) -> Path:
    return Path(out) / "table2" / name


def planned_table2(out: Path, scale: float, runs: int, gmax=TABLE2_GMAX, pop_size: int = TABLE2_POP_SIZE):
    """``(label, RunConfig, run directory)`` for every run, seed by seed: the hybrid for each ``G``
    (``table2/gmax_G_seedR``), each followed by DE alone with the simulations that hybrid spent
    (``de_evals_G_seedR``) and DE alone for that hybrid's wall time (``de_time_G_seedR``).

    A generator: the DE budgets are read from the finished runs before them, so run each item
    (e.g. :func:`mechatron.experiments.paper1.run_one`) before asking for the next. A DE run
    already on disk keeps its stored budget (the wall-time budget is a measurement).
    """
    gmax = _check_table2(scale, runs, gmax, pop_size)
    sweep = table2_sweep(scale, gmax)
    if not sweep:
        return
    for seed in range(1, runs + 1):
        for G in sweep:
            name = f"{G}_seed{seed}"
            yield f"gmax_{name}", hybrid_run_config(G, seed, pop_size), _run_dir(out, f"gmax_{name}")
            hybrid = read_run_info(_run_dir(out, f"gmax_{name}"))
            spent = int(hybrid["summary"]["evaluations"])
            evals_dir = _run_dir(out, f"de_evals_{name}")
            yield f"de_evals_{name}", _stored_or(evals_dir, de_run_config(spent, seed, pop_size)), evals_dir
            de = read_run_info(evals_dir)
            rate = float(de["summary"]["evaluations"]) / max(float(de["summary"]["elapsed_seconds"]), 1e-9)
            time_dir = _run_dir(out, f"de_time_{name}")
            budget = int(round(rate * float(hybrid["summary"]["elapsed_seconds"])))
            yield f"de_time_{name}", _stored_or(time_dir, de_run_config(budget, seed, pop_size)), time_dir


def _stored_or(run_dir: Path, config: RunConfig) -> RunConfig:
    if (run_dir / "run.json").exists():
        return RunConfig.from_dict(read_run_info(run_dir)["config"])
    return config


def run_table2(out: Path, scale: float, runs: int, gmax=TABLE2_GMAX, pop_size: int = TABLE2_POP_SIZE,
               progress=None) -> None:
    """Run (or resume, or skip when complete) every run of :func:`planned_table2`."""
    for _, config, run_dir in planned_table2(out, scale, runs, gmax, pop_size):
        run_one(config, run_dir, progress=progress)


def _number(value):
    if value in (None, ""):
        return None
    value = float(value)
    return value if np.isfinite(value) else None


def _simulated_J(value):
    """J of a simulated design, None for an unsimulated one (``FAILED_OBJECTIVE``, beyond ``CLIP``)."""
    from mechatron.problems.base import CLIP

    value = _number(value)
    return value if value is not None and abs(value) <= CLIP else None


_HYBRID_INTS = ("generation", "FE", "FNE", "unsimulated", "FE_generation", "FNE_generation", "unsimulated_generation")
_HYBRID_NUMBERS = ("elapsed_seconds", "mean_violations", "feasible_fraction", "best_J")


def _hybrid_history(run_dir: Path) -> list[dict]:
    """``history.csv`` of a hybrid or DE run (:func:`read_history`), the columns read here checked by type."""
    rows = read_history(run_dir)
    for line, row in enumerate(rows, start=2):
        checks = [(k, _is_count(row.get(k)), "an integer >= 0") for k in _HYBRID_INTS]
        checks += [(k, _is_real(row.get(k)), "a number") for k in _HYBRID_NUMBERS]
        checks += [("mean_J", row.get("mean_J") is None or _is_real(row["mean_J"]), "a number or empty"),
                   ("best_feasible", isinstance(row.get("best_feasible"), bool), "True or False"),
                   ("phase", row.get("phase") in ("de", "sqp"), "de or sqp")]
        if row.get("phase") == "sqp":
            checks += [("sqp_iterations", _is_count(row.get("sqp_iterations")), "an integer >= 0")]
        for key, ok, want in checks:
            if not ok:
                raise RunFileError(f"{run_dir / 'history.csv'}: line {line}, column {key!r} must be {want}, got "
                                   f"{short_repr(row.get(key))}; it was left untouched")
    return rows


def _is_count(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _is_real(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def read_hybrid_run(run_dir: Path) -> dict:
    """One finished hybrid or DE run: the DE phase's counts and times, its best at ``G_max``, the
    SQP's outcome (hybrid) and the final best; ``history`` holds the per-generation rows."""
    run_dir = Path(run_dir)
    info = read_run_info(run_dir)
    if info.get("status") != "complete":
        raise ValueError(f"{run_dir} is not complete (status {info.get('status')!r}); rerun the command to finish it")
    best = read_best(run_dir)
    history = _hybrid_history(run_dir)
    de_rows = [r for r in history if r["phase"] == "de"]
    sqp_rows = [r for r in history if r["phase"] == "sqp"]
    summary = info.get("summary") or {}
    damage = ("history.csv has no DE rows" if not de_rows else "best.json has an empty F" if not best["F"]
              else None if {"evaluations", "elapsed_seconds"} <= set(summary)
              else "run.json lacks summary.evaluations or summary.elapsed_seconds")
    if damage is not None:
        raise RunFileError(f"{run_dir} is damaged: {damage}; it was left untouched")
    config = RunConfig.from_dict(info["config"])
    last = de_rows[-1]
    feasible_from = next((r["generation"] for r in de_rows if r["feasible_fraction"] == 1.0), None)
    record = dict(
        dir=run_dir.name, seed=config.seed, algorithm=config.algorithm,
        budget=config.evaluations, generations=last["generation"],
        pop_size=int(config.engine_config().pop_size),
        de_seconds=float(last["elapsed_seconds"]), FE=last["FE"] - last["unsimulated"],
        FNE=last["FNE"], NS=last["unsimulated"],
        J_gmax=_simulated_J(last["best_J"]), feasible_gmax=last["best_feasible"] is True,
        all_feasible_generation=feasible_from,
        evaluations=int(summary["evaluations"]), seconds=float(summary["elapsed_seconds"]),
        J=_simulated_J(best["F"][0]), status=best["status"], found_by=best["found_by"], sqp=None,
        history=dict(generation=[int(r["generation"]) for r in de_rows],
                     mean_J=[_number(r["mean_J"]) for r in de_rows],
                     best_J=[_simulated_J(r["best_J"]) for r in de_rows],
                     mean_violations=[float(r["mean_violations"]) for r in de_rows],
                     FE_generation=[r["FE_generation"] - r["unsimulated_generation"] for r in de_rows],
                     NS_generation=[r["unsimulated_generation"] for r in de_rows],
                     FNE_generation=[r["FNE_generation"] for r in de_rows]))
    if sqp_rows:
        s = sqp_rows[-1]
        record["sqp"] = dict(seconds=float(s["elapsed_seconds"]) - record["de_seconds"],
                             iterations=s["sqp_iterations"],
                             FE=s["FE_generation"] - s["unsimulated_generation"],
                             FNE=s["FNE_generation"], NS=s["unsimulated_generation"], message=s.get("sqp_message") or "",
                             start_feasible=record["feasible_gmax"], diverged=best["status"] != "feasible")
    return record


def analyse_table2(out: Path, scale: float, runs: int, gmax=TABLE2_GMAX, pop_size: int = TABLE2_POP_SIZE) -> dict:
    """Every finished run of :func:`planned_table2` under ``out`` (missing ones are skipped and named)."""
    gmax = _check_table2(scale, runs, gmax, pop_size)
    sweep = table2_sweep(scale, gmax)
    result = {"scale": scale, "runs": runs, "pop_size": pop_size, "sweep": {str(G): p for G, p in sweep.items()},
              "hybrid": {}, "de_evals": {}, "de_time": {}, "missing": []}
    for seed in range(1, runs + 1):
        for G in sweep:
            for kind, name in (("hybrid", "gmax"), ("de_evals", "de_evals"), ("de_time", "de_time")):
                run_dir = _run_dir(out, f"{name}_{G}_seed{seed}")
                if not (run_dir / "best.json").exists():
                    result["missing"].append(run_dir.name)
                    continue
                result[kind].setdefault(str(G), {})[str(seed)] = read_hybrid_run(run_dir)
    result["largest"] = str(max(sweep)) if sweep else None
    return result


def fig6_series(table2: dict) -> dict | None:
    """Fig. 6 for the largest ``G_max``, seed 1: generation, mean J of the simulated members, the
    best member's J (NaN while it is not simulated), mean violated constraints, and the first
    all-feasible generation (None if never)."""
    runs = table2["hybrid"].get(table2["largest"] or "", {})
    if not runs:
        return None
    record = runs[min(runs, key=int)]
    h = record["history"]
    return dict(seed=record["seed"], G=int(table2["largest"]), generation=np.asarray(h["generation"]),
                mean_J=np.asarray([np.nan if v is None else v for v in h["mean_J"]]),
                best_J=np.asarray([np.nan if v is None else v for v in h["best_J"]]),
                mean_violations=np.asarray(h["mean_violations"]), all_feasible=record["all_feasible_generation"])


def _per_seed(records: dict, key: str) -> list:
    return [records[s][key] for s in sorted(records, key=int)]


def _better(hybrid: dict, de: dict, what: str) -> Verdict:
    """Hybrid's final best against DE's over the same seeds (feasible beats infeasible, then J)."""
    seeds = sorted(set(hybrid) & set(de), key=int)
    if len(seeds) < 2:
        return claim_verdict(None, f"{len(seeds)} seed(s) with both runs; the rule needs at least 2")
    h_ok = [hybrid[s]["status"] == "feasible" for s in seeds]
    d_ok = [de[s]["status"] == "feasible" for s in seeds]
    if not any(h_ok) and not any(d_ok):
        return claim_verdict(None, "no run found a feasible design")
    if all(h_ok) and all(d_ok):
        return compare([hybrid[s]["J"] for s in seeds], [de[s]["J"] for s in seeds], "<",
                       names=("hybrid J*", f"DE J ({what})"))
    if all(h_ok) and not any(d_ok):
        return claim_verdict(True)  # feasible beats infeasible in every seed
    if all(d_ok) and not any(h_ok):
        return claim_verdict(False)
    return claim_verdict(None, "feasibility differs from seed to seed")


def table2_claims(t: dict) -> list[tuple[str, Verdict, str]]:
    """``(claim, Verdict, our numbers)`` for Table 2 / Fig. 6 and the hybrid against DE alone."""
    rows = []
    fmt = lambda records: ", ".join(f"seed {r['seed']}: {_fmt(r['J'])} ({r['status']}, {r['evaluations']:,} "
                                    f"sim., {r['seconds']:.0f} s)" for r in (records[s] for s in sorted(records, key=int)))
    # one row per G at which the hybrid or this DE found a feasible design
    for kind, what in (("de_evals", "equal simulations"), ("de_time", "equal wall time")):
        decidable = [G for G in sorted(t["hybrid"], key=int)
                     if any(r["status"] == "feasible" for k in ("hybrid", kind) for r in t[k].get(G, {}).values())]
        for G in decidable:
            hybrid = t["hybrid"][G]
            rows.append((f"Table 2 / issue 6: the hybrid ends better than DE alone at {what} "
                         f"(G_max {'/'.join(map(str, t['sweep'][G]))}, ours {G})",
                         _better(hybrid, t[kind].get(G, {}), what),
                         f"hybrid {fmt(hybrid)}; DE {fmt(t[kind].get(G, {}))}"))
        if not decidable:
            rows.append((f"Table 2 / issue 6: the hybrid ends better than DE alone at {what}",
                         claim_verdict(None, "no run found a feasible design" if t["hybrid"] else "no hybrid run"),
                         f"G = {', '.join(sorted(t['hybrid'], key=int))}"))
    # FE > FNE once the whole population is feasible
    after = {}
    for G, records in t["hybrid"].items():
        for s, r in records.items():
            k = r["all_feasible_generation"]
            if k is not None and k < r["generations"]:
                fe, fne, ns = (np.asarray(r["history"][c])[np.asarray(r["history"]["generation"]) > k]
                               for c in ("FE_generation", "FNE_generation", "NS_generation"))
                if s not in after or int(G) > after[s][0]:
                    after[s] = (int(G), fe.mean(), fne.mean(), k, ns.mean())
    if len(after) >= 2:
        v = compare([a[1] for a in after.values()], [a[2] for a in after.values()], ">",
                    names=("FE per generation", "FNE per generation"))
    else:
        v = claim_verdict(None, f"{len(after)} seed(s) reach an all-feasible population before G_max; the rule needs 2")
    rows.append(("Section 3.3: FE > FNE once all members are feasible", v,
                 "; ".join(f"seed {s} (G_max {a[0]}, all feasible from generation {a[3]}): {a[1]:.1f} FE vs "
                           f"{a[2]:.1f} FNE ({a[4]:.1f} NS) per generation after it"
                           for s, a in sorted(after.items())) or "never"))
    # a larger G_max does not always give a better J*
    feasible = [G for G in sorted(t["hybrid"], key=int)
                if len(t["hybrid"][G]) >= 2 and all(r["status"] == "feasible" for r in t["hybrid"][G].values())]
    if len(feasible) >= 2:
        steps = [compare(_per_seed(t["hybrid"][b], "J"), _per_seed(t["hybrid"][a], "J"), "<",
                         names=(f"J*(G={b})", f"J*(G={a})")) for a, b in zip(feasible, feasible[1:])]
        worse = [s for s in steps if s.status == NOT_CONFIRMED]
        v = claim_verdict(True) if worse else (claim_verdict(False) if all(s.status == CONFIRMED for s in steps) else
                                         claim_verdict(None, "; ".join(s.reason for s in steps if s.reason)))
    else:
        v = claim_verdict(None, f"{len(feasible)} G_max value(s) with a feasible J* in every seed (>= 2 seeds); need 2")
    means = ", ".join(f"G {G}: {np.mean(_per_seed(t['hybrid'][G], 'J')):.5f}" for G in feasible)
    rows.append(("Section 3.3: a larger G_max does not always give a better J*", v, f"mean J* {means or 'none'}"))
    # SQP from an infeasible start diverges
    starts = [r for records in t["hybrid"].values() for r in records.values()
              if r["sqp"] is not None and not r["sqp"]["start_feasible"]]
    seeds = {r["seed"] for r in starts}
    if not starts:
        v = claim_verdict(None, "every SQP started from a feasible design")
    elif len(seeds) < 2:
        v = claim_verdict(None, f"infeasible SQP starts in {len(seeds)} seed; the rule needs 2")
    else:
        v = claim_verdict(all(r["sqp"]["diverged"] for r in starts))
    rows.append(("Table 2: the SQP from an infeasible start diverges (small G_max)", v,
                 f"{sum(r['sqp']['diverged'] for r in starts)} of {len(starts)} infeasible starts end infeasible "
                 f"(G = {', '.join(sorted({str(r['generations']) for r in starts}, key=int)) or '-'})"))
    return rows


def table2_rows(t: dict) -> list[dict]:
    """One row per (G, seed) of the sweep with the paper's row for its first G_max."""
    rows = []
    for G in sorted(t["hybrid"], key=int):
        for s in sorted(t["hybrid"][G], key=int):
            r = t["hybrid"][G][s]
            q = r["sqp"] or {}
            div = bool(q) and q["diverged"] and not q["start_feasible"]
            rows.append(dict(G_paper="/".join(map(str, t["sweep"][G])), G=int(G), seed=int(s), pop_size=r["pop_size"],
                             de_seconds=r["de_seconds"], FE=r["FE"], FNE=r["FNE"], NS=r["NS"], J_gmax=r["J_gmax"],
                             feasibility="F" if r["feasible_gmax"] else "U", sqp_seconds=q.get("seconds"),
                             sqp_iterations=q.get("iterations"), J_star="Div." if div else r["J"],
                             final_status=r["status"], sqp_FE=q.get("FE"), sqp_FNE=q.get("FNE"), sqp_NS=q.get("NS"),
                             sqp_message=q.get("message")))
    return rows


_LETTER = {"feasible": "F", "infeasible": "U", "failed": "failed"}


def table2_markdown(t: dict) -> tuple[list[str], str]:
    """The markdown of Table 2 (ours beside the paper's) and ``table2.csv``."""
    rows = table2_rows(t)
    columns = list(rows[0]) if rows else ["G_paper"]
    csv_text = "\n".join([",".join(columns)] + [",".join("" if row[c] is None else str(row[c]) for c in columns)
                                                 for row in rows]) + "\n"
    lines = ["| G_max paper (ours) | seed | DE s | FE | FNE | NS | J at G_max | SQP s | iter. | J* | SQP FE | SQP FNE "
             "| SQP NS | paper: DE h, FE, FNE, J | paper: SQP h, iter., J*, FE, FNE |", "|" + "---|" * 15]
    for row in rows:
        p = PAPER_TABLE2.get(int(row["G_paper"].split("/")[0]))
        paper_de = f"{p[0]}, {p[1]:,}, {p[2]:,}, {p[3]} ({'F' if p[4] else 'U'})" if p else "—"
        paper_sqp = ("Div." if p[5] is None else ", ".join(f"{v:,}" if isinstance(v, int) else str(v) for v in p[5])) \
            if p else "—"
        star = "Div." if row["J_star"] == "Div." else f"{_fmt(row['J_star'], 5)} ({_LETTER[row['final_status']]})"
        lines.append(f"| {row['G_paper']} ({row['G']}) | {row['seed']} | {row['de_seconds']:.1f} | {row['FE']:,} | "
                     f"{row['FNE']:,} | {row['NS']:,} | {_fmt(row['J_gmax'], 5)} ({row['feasibility']}) | "
                     f"{_fmt(row['sqp_seconds'], 3)} | {row['sqp_iterations']} | "
                     f"{star} | {_fmt(row['sqp_FE'])} | {_fmt(row['sqp_FNE'])} | {_fmt(row['sqp_NS'])} | {paper_de} | "
                     f"{paper_sqp} |")
    return lines, csv_text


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
    else:
        rows.append(("Table 2 / Fig. 6: the hybrid ends better than DE alone (G_max sweep)",
                     verdict(None, "the G_max sweep was not run (--table2-gmax none)"), "not run"))
    return rows


def _fmt(v, digits=6):
    return "—" if v is None else f"{v:.{digits}g}"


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
    head += [f"Budget: {len(records)} runs, {sum(r['evaluations'] for r in records):,} simulations, "
             f"{sum(r['seconds'] for r in records):,.0f} s of wall time (sum over the runs, on a shared 2-core "
             "machine).", ""]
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
