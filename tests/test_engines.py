"""The engine protocol and table (mechatron.algorithms.engine) and MOEED's typed ask/tell record
(mechatron.algorithms.pending): a toy engine registered by name is driven, checkpointed and resumed
by the runner like ours; the record round-trips through checkpoint data, and bad data is refused."""

import csv
import json
from dataclasses import asdict, dataclass

import numpy as np
import pytest

from mechatron.algorithms import engine as engines
from mechatron.algorithms.dominance import FEASIBLE, evaluate
from mechatron.algorithms.engine import ENGINES, EngineSpec, engine_spec, register_engine
from mechatron.algorithms.moeed import EngineState, MOEEDConfig, MOEEDEngine
from mechatron.algorithms.pending import Pending
from mechatron.experiments import RunConfig, load_checkpoint, read_run_info, resume_run, start_run
from mechatron.experiments.config import CHECKPOINT_FORMAT, CHECKPOINT_VERSION
from mechatron.statedata import DataError, array_field, data_file_bytes, field, read_data_file
from test_checkpoint_data import ZDT, _Stop, _legacy_bytes, _stop_after  # interruptions, a version-1 envelope


# -- a toy engine: random search keeping the non-dominated feasible designs seen -----------------------
@dataclass(frozen=True)
class ToyConfig:
    pop_size: int = 8
    max_evaluations: int = 80

    def __post_init__(self):
        if not (isinstance(self.pop_size, int) and self.pop_size >= 1):
            raise ValueError(f"pop_size must be an integer >= 1, got {self.pop_size!r}")


@dataclass
class ToyState:
    rng: np.random.Generator
    X: np.ndarray  # the front (n, n_var)
    F: np.ndarray  # (n, n_obj)
    generation: int = 0
    n_evaluations: int = 0
    n_failed: int = 0

    def to_data(self) -> dict:
        return {"rng": self.rng, "X": self.X, "F": self.F, "generation": self.generation,
                "n_evaluations": self.n_evaluations, "n_failed": self.n_failed}

    @classmethod
    def from_data(cls, data, where="state"):
        return cls(field(data, "rng", np.random.Generator, where), array_field(data, "X", where, 2),
                   array_field(data, "F", where, 2),
                   **{k: field(data, k, int, where, minimum=0) for k in ("generation", "n_evaluations", "n_failed")})


class ToyEngine:
    keeps_archive = True

    def __init__(self, config: ToyConfig):
        self.config = config

    def start(self, problem, seed):
        return ToyState(np.random.default_rng(seed), np.zeros((0, problem.n_var)), np.zeros((0, problem.n_obj)))

    def step(self, state, problem):
        xl, xu = np.asarray(problem.xl, float), np.asarray(problem.xu, float)
        X = xl + state.rng.random((self.config.pop_size, len(xl))) * (xu - xl)
        ev = evaluate(problem, X)
        keep = ev.tier == FEASIBLE
        X, F = np.concatenate([state.X, X[keep]]), np.concatenate([state.F, ev.F[keep]])
        dominated = np.array([np.any(np.all(F <= f, axis=1) & np.any(F < f, axis=1)) for f in F], dtype=bool)
        state.X, state.F = X[~dominated], F[~dominated]
        state.n_evaluations += len(ev)
        state.n_failed += int(np.sum(ev.tier == 2))
        state.generation += 1
        return state

    def finished(self, state):
        return state.n_evaluations >= self.config.max_evaluations

    def front(self, state):
        return state.X, state.F

    def history_row(self, state):
        return {"generation": state.generation, "evaluations": state.n_evaluations, "archive_size": len(state.X)}

    def artifacts(self, state, problem):
        return {"toy.json": {"front_size": len(state.X), "n_var": int(problem.n_var)}}

    def summary(self, artifacts):
        return {"toy_front_size": artifacts["toy.json"]["front_size"]}

    def config_record(self):
        return asdict(self.config)


def _toy_options(options):
    unknown = [k for k in options if k != "pop_size"]
    if unknown:
        raise ValueError(f"algorithm_options: unknown option(s) {unknown}; valid options: pop_size")


TOY = EngineSpec("toy", ToyConfig, ToyEngine, "toy", ToyState,
                 plan=lambda evaluations, options: ToyConfig(**options, max_evaluations=evaluations),
                 check_options=_toy_options)


@pytest.fixture
def toy():
    register_engine(TOY)
    yield TOY
    del ENGINES["toy"]


def _history(path):
    with open(path, newline="") as handle:
        return [{k: v for k, v in row.items() if k != "elapsed_seconds"} for row in csv.DictReader(handle)]


def test_a_registered_engine_is_driven_checkpointed_and_resumed_by_the_runner(toy, tmp_path):
    config = RunConfig(problem="pymoo:zdt1", algorithm="toy", evaluations=120, seed=5,
                       algorithm_options={"pop_size": 6})
    whole = tmp_path / "whole"
    summary = start_run(config, whole)
    info = read_run_info(whole)
    assert summary.status == "complete" and summary.evaluations == 120 and summary.generations == 20
    assert info["engine_config"] == {"pop_size": 6, "max_evaluations": 120}  # the engine's config_record
    toy_json = json.loads((whole / "toy.json").read_text())
    assert toy_json == {"problem": "pymoo:zdt1", "problem_options": {}, "algorithm": "toy",
                        "front_size": summary.archive_size, "n_var": 30}
    assert info["summary"]["toy_front_size"] == summary.archive_size > 0 and info["files"]["toy"] == "toy.json"
    assert (whole / "fronts.npz").exists()  # keeps_archive: the front's snapshots

    cut = tmp_path / "cut"
    with pytest.raises(_Stop):
        start_run(config, cut, progress=_stop_after(7))
    saved = load_checkpoint(cut / "checkpoint.npz")
    assert isinstance(saved["state"], ToyState) and saved["state"].generation == 7
    resume_run(cut)
    assert (cut / "pareto.csv").read_bytes() == (whole / "pareto.csv").read_bytes()
    assert _history(cut / "history.csv") == _history(whole / "history.csv")
    assert (cut / "toy.json").read_bytes() == (whole / "toy.json").read_bytes()

    with pytest.raises(ValueError, match=r"unknown option\(s\) \['eef'\]; valid options: pop_size"):
        RunConfig(problem="pymoo:zdt1", algorithm="toy", evaluations=120, seed=1, algorithm_options={"eef": 0.5})


def test_the_table_refuses_a_taken_name_or_kind_and_names_the_valid_ones(toy):
    with pytest.raises(ValueError, match="engine name 'toy' is taken; registered: moeed, mode, de, hybrid"):
        register_engine(TOY)
    with pytest.raises(ValueError, match="state kind 'moeed' already names EngineState"):
        register_engine(EngineSpec("toy2", ToyConfig, ToyEngine, "moeed", ToyState, plan=TOY.plan))
    with pytest.raises(TypeError, match="register_engine takes an EngineSpec"):
        register_engine("toy3")
    with pytest.raises(ValueError, match=r"algorithm: unknown algorithm 'tyo'; valid names: moeed, .*toy"):
        engine_spec("tyo")
    assert engine_spec("TOY") is toy


def test_defaults_live_in_the_configs():
    """The pymoo adapters' constructor defaults are the configs' fields (nothing repeated)."""
    import inspect

    from mechatron.algorithms import DE, MODE, MOEED, HybridConfig, HybridDESQP

    for cls, config in ((MOEED, MOEEDConfig), (MODE, MOEEDConfig), (HybridDESQP, HybridConfig), (DE, HybridConfig)):
        defaults = {k: p.default for k, p in inspect.signature(cls.__init__).parameters.items()
                    if p.default is not inspect.Parameter.empty and hasattr(config, k)
                    and k not in ("max_generations", "switch_generation")}
        assert defaults and all(v == getattr(config, k) for k, v in defaults.items()), (cls, defaults)
    assert MOEED().config == MOEEDConfig() and HybridDESQP().config == HybridConfig()


# -- MOEED's typed record ---------------------------------------------------------------------------
def _asked(adaptation, generations):
    """A MOEED state on ZDT1 after ``generations`` told generations and one more ask."""
    problem = RunConfig(problem="pymoo:zdt1", evaluations=1000, seed=1).build_problem()
    engine = MOEEDEngine(MOEEDConfig(pop_size=10, second_pop_size=12, max_generations=8, eef=0.5,
                                     adaptation=adaptation))
    state = engine.start(problem.xl, problem.xu, np.random.default_rng(2))
    for _ in range(generations + 1):
        X = engine.ask(state)
        engine.tell(state, X, evaluate(problem, X))
    return problem, engine, state, engine.ask(state)


def _through_checkpoint_data(tree):
    return read_data_file(data_file_bytes(tree, CHECKPOINT_FORMAT, CHECKPOINT_VERSION), CHECKPOINT_FORMAT,
                          CHECKPOINT_VERSION)


@pytest.mark.parametrize("adaptation, generations, kind, keys", [("jde", 1, "phase1", ["CR", "F", "kind"]),
                                                                 ("none", 1, "phase1", ["kind"]),
                                                                 ("none", 6, "phase2", ["base", "base_F", "kind"])])
def test_the_record_is_the_dict_of_older_checkpoints_and_tell_continues_from_it(adaptation, generations, kind,
                                                                                 keys):
    problem, engine, state, X = _asked(adaptation, generations)
    assert isinstance(state.pending, Pending) and state.pending.kind == kind
    tree = state.to_data()
    assert sorted(tree["pending"]) == keys  # the dict older versions wrote, key for key
    loaded = EngineState.from_data(_through_checkpoint_data(tree))
    assert isinstance(loaded.pending, Pending)
    ev = evaluate(problem, X)
    engine.tell(state, X, ev)
    engine.tell(loaded, X, ev)
    assert loaded.pending is None and state.pending is None and loaded.to_data()["pending"] == {}
    assert np.array_equal(loaded.archive.F, state.archive.F) and np.array_equal(loaded.X, state.X)
    assert loaded.rng.bit_generator.state == state.rng.bit_generator.state


def test_an_old_dict_pending_is_read_and_bad_ones_are_refused_naming_the_key():
    problem, engine, state, X = _asked("jde", 1)
    tree = _through_checkpoint_data(state.to_data())
    F, CR = tree["pending"]["F"], tree["pending"]["CR"]
    old = EngineState.from_data({**tree, "pending": {"kind": "phase1", "F": F, "CR": CR}})
    assert np.array_equal(old.pending.F, F) and old.pending["CR"] is old.pending.CR and "F" in old.pending
    bad = [({"kind": "phase3"}, r"state.pending.kind: must be one of initial, phase1, phase2, got 'phase3'"),
           ({"kind": "phase1", "G": F},
            r"state.pending: unknown key\(s\) G; valid keys: kind, F, CR, shade_F, shade_CR, base, base_F"),
           ({"F": F, "CR": CR}, r"state.pending.kind: must be one of"),
           ({"kind": "phase1", "F": F}, r"kind 'phase1' takes no arrays or \{CR, F\} or \{shade_CR, shade_F\}, got \{F\}"),
           ({"kind": "phase1", "shade_F": F, "CR": CR}, r"got \{CR, shade_F\}"),
           ({"kind": "phase1", "shade_F": F[:3], "shade_CR": CR[:3]},
            r"shade_F \(3,\) and shade_CR \(3,\) must have one entry per trial \(10\)"),
           ({"kind": "initial", "F": F, "CR": CR}, r"kind 'initial' takes no arrays, got \{CR, F\}"),
           ({"kind": "phase1", "F": F[:3], "CR": CR[:3]}, r"F \(3,\) and CR \(3,\) must have one entry per trial \(10\)"),
           ({"kind": "phase1", "F": F.astype(str), "CR": CR}, r"state.pending.F: expected a 1-d array of 'f'"),
           ({"kind": "phase2", "base": np.zeros(4, int), "base_F": np.zeros((4, 3))},
            r"base_F \(4, 3\) must have one row per trial and base_F 2 columns"),
           ({"kind": "phase2", "base": -np.ones(4, int), "base_F": np.zeros((4, 2))}, r"base \(4,\) \(indices >= 0\)"),
           ([1, 2], r"state.pending: expected dict, got list")]
    for pending, message in bad:
        with pytest.raises(DataError, match=message):
            EngineState.from_data({**tree, "pending": pending})
    with pytest.raises(DataError, match=r"my.pending.kind"):
        Pending.of({"kind": None}, "my.pending")


def test_a_version_1_checkpoint_with_the_old_dict_pending_resumes_identically(tmp_path):
    """Old versions pickled ``EngineState.pending`` as a dict (``{}`` after tell): such a checkpoint.pkl
    loads (the dict read as the record) and resumes to the uninterrupted run's front."""
    start_run(ZDT, tmp_path / "whole")
    run = tmp_path / "run"
    with pytest.raises(_Stop):
        start_run(ZDT, run, progress=_stop_after(4))
    data = load_checkpoint(run / "checkpoint.npz")
    data["state"].pending = {}
    old = {k: data[k] for k in ("config", "state", "history", "elapsed_seconds", "mechatron_version", "fronts")}
    (run / "checkpoint.pkl").write_bytes(_legacy_bytes(old))
    (run / "checkpoint.npz").unlink()
    assert load_checkpoint(run / "checkpoint.pkl")["state"].pending is None
    resume_run(run)
    assert (run / "pareto.csv").read_bytes() == (tmp_path / "whole" / "pareto.csv").read_bytes()


def test_the_runner_knows_no_engine_by_type():
    """The driver (runner.py, checkpoints.py) has no isinstance on an engine's or a state's type and no
    algorithm's name in its code (docstrings aside): the table has them."""
    import ast
    import inspect

    from mechatron.experiments import checkpoints, runner

    names = set(engines.ENGINES) | set(engines.state_classes())  # "pymoo" aside: run.json's versions name it
    names.discard("pymoo")
    for module in (runner, checkpoints):
        tree = ast.parse(inspect.getsource(module))
        docstrings = {id(n.value) for n in ast.walk(tree) if isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant)}
        strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)
                   and id(n) not in docstrings}
        assert not strings & names, (module.__name__, strings & names)
        checks = [ast.unparse(n) for n in ast.walk(tree)
                  if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "isinstance"]
        assert checks and not [c for c in checks if "Engine" in c or "State" in c], checks


def test_a_checkpoint_whose_state_is_another_engines_is_refused(tmp_path):
    """The checkpoint is untrusted: a state of another engine's kind than the run's algorithm is refused."""
    from mechatron.experiments import CheckpointError
    from mechatron.experiments.config import CHECKPOINT

    run = tmp_path / "run"
    with pytest.raises(_Stop):
        start_run(ZDT, run, progress=_stop_after(4))
    tree = read_data_file((run / CHECKPOINT).read_bytes(), CHECKPOINT_FORMAT, CHECKPOINT_VERSION)
    tree["config"]["algorithm"] = "de"  # a single-objective engine's run would need another problem: names suffice
    tree["config"]["problem"] = "pymoo:g1"
    tree["config"]["algorithm_options"] = {}
    (run / CHECKPOINT).write_bytes(data_file_bytes(tree, CHECKPOINT_FORMAT, CHECKPOINT_VERSION))
    (run / "run.json").unlink()
    with pytest.raises(CheckpointError, match=r"holds a 'moeed' state, not the 'de' run's; nothing was changed"):
        resume_run(run)
