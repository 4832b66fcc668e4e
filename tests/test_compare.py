"""``mechatron compare``, pymoo's algorithms as run engines, and runs on a Dask cluster (issue 8)."""

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from mechatron.cli import app
from mechatron.executors import dask_client
from mechatron.experiments.compare import AlgorithmSpec, compare, parse_algorithms, run_configs
from mechatron.experiments.runner import RunConfig, resume_run, start_run


def test_parse_algorithms_with_options():
    specs = parse_algorithms("moeed:preset=improved:eef=0.5, mode,nsga2:pop_size=50,gde3:F=[0.3,0.9]")
    assert specs == [AlgorithmSpec("moeed", {"preset": "improved", "eef": 0.5}), AlgorithmSpec("mode"),
                     AlgorithmSpec("nsga2", {"pop_size": 50}), AlgorithmSpec("gde3", {"F": [0.3, 0.9]})]
    assert specs[0].label == "moeed-eef=0.5-preset=improved"
    for bad, words in (("", "at least one"), ("moeed,,mode", "empty entry"), ("moeed:eef", "key=value"),
                       ("moeed:eef=0.5:eef=0.6", "twice"), ("mode,mode", "twice")):
        with pytest.raises(ValueError, match=words):
            parse_algorithms(bad)


def test_unknown_options_are_refused_naming_the_valid_ones():
    with pytest.raises(ValueError, match="unknown option.*'pop_sise'.*valid options: pop_size, n_offsprings"):
        run_configs("pymoo:zdt1", parse_algorithms("nsga2:pop_sise=20"), 1, 400)
    with pytest.raises(ValueError, match="unknown option.*'archive_sze'"):
        run_configs("pymoo:zdt1", parse_algorithms("mode:archive_sze=3"), 1, 400)
    with pytest.raises(ValueError, match="unknown algorithm 'nsga9'.*nsga2, gde3"):
        run_configs("pymoo:zdt1", parse_algorithms("nsga9"), 1, 400)
    with pytest.raises(ValueError, match="seeds must be a positive integer"):
        run_configs("pymoo:zdt1", parse_algorithms("nsga2"), 0, 400)
    with pytest.raises(ValueError, match="GDE3|variant"):
        RunConfig(problem="pymoo:zdt1", algorithm="gde3", algorithm_options={"variant": "DE/nonsense"},
                  evaluations=400, seed=1)


@pytest.mark.parametrize("algorithm", ["nsga2", "gde3"])
def test_pymoo_run_interrupted_and_resumed_is_identical(tmp_path, algorithm):
    config = RunConfig(problem="pymoo:zdt2", algorithm=algorithm, algorithm_options={"pop_size": 20},
                       evaluations=600, seed=5, checkpoint_seconds=None, checkpoint_generations=4)
    start_run(config, tmp_path / "whole")

    def stop(row):
        if row["generation"] == 9:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        start_run(config, tmp_path / "cut", progress=stop)
    assert json.loads((tmp_path / "cut" / "run.json").read_text())["status"] == "interrupted"
    summary = resume_run(tmp_path / "cut")
    assert summary.evaluations == 600 and summary.archive_size > 0
    for name in ("pareto.csv", "fronts.npz"):
        assert (tmp_path / "whole" / name).read_bytes() == (tmp_path / "cut" / name).read_bytes(), name
    with np.load(tmp_path / "whole" / "fronts.npz") as fronts:
        assert fronts["evaluations"][-1] == 600 and len(fronts["evaluations"]) >= 20


def _table(out):
    with open(out / "compare.csv", newline="") as handle:
        return [{k: v for k, v in row.items() if k != "wall_seconds"} for row in csv.DictReader(handle)]


@pytest.mark.slow
def test_compare_on_a_local_cluster_equals_serial(tmp_path):
    """Four algorithms x three seeds on ZDT3, serially and as tasks on two worker processes."""
    specs = parse_algorithms("moeed:pop_size=20:second_pop_size=20,mode:pop_size=20,nsga2:pop_size=20,"
                             "gde3:pop_size=20")
    serial = compare("pymoo:zdt3", specs, 3, 400, tmp_path / "serial", plots=False)
    with dask_client(local_cluster=2) as client:
        assert len(client.nthreads()) == 2
        cluster = compare("pymoo:zdt3", specs, 3, 400, tmp_path / "cluster", plots=False, client=client)
    assert len(serial.rows) == 12
    assert _table(tmp_path / "serial") == _table(tmp_path / "cluster")
    for row in serial.rows:
        a, b = (tmp_path / side / row["run_dir"] for side in ("serial", "cluster"))
        assert (a / "pareto.csv").read_bytes() == (b / "pareto.csv").read_bytes(), row["run_dir"]
    # the indicators: IGD against ZDT3's true front, hypervolume on its normalisation
    assert all(r["igd"] is not None and r["igd"] > 0 and 0 <= r["hypervolume"] < 1.1 ** 2 for r in serial.rows)
    assert serial.setup["normalisation"]["from"] == "reference front"


def test_compare_command_writes_tables_and_plots_and_resumes(tmp_path):
    out = tmp_path / "cmp"
    args = ["compare", "--problem", "pymoo:zdt1", "--algorithms", "nsga2:pop_size=10,mode:pop_size=10",
            "--seeds", "2", "--evaluations", "200", "--out", str(out)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    for name in ("compare.md", "compare.csv", "compare.json", "fronts.png", "hypervolume.png"):
        assert (out / name).exists(), name
    table = (out / "compare.md").read_text()
    assert "| nsga2-pop_size=10 | 2/2 |" in table and "| mode-pop_size=10 | 2/2 |" in table
    assert (out / "nsga2-pop_size=10" / "seed-2" / "run.json").exists()
    first = _table(out)
    again = CliRunner().invoke(app, args)  # complete runs are reused, the table is the same
    assert again.exit_code == 0, again.output
    assert _table(out) == first
    bad = CliRunner().invoke(app, args[:4] + ["nsga2:pop_sise=10"] + args[5:])
    assert bad.exit_code == 2 and "pop_sise" in bad.output and "valid options" in bad.output
    other = CliRunner().invoke(app, args[:-3] + ["300", "--out", str(out)])  # another budget into the same OUT
    assert other.exit_code == 2 and "another configuration" in other.output


def test_cluster_options_are_checked():
    with pytest.raises(ValueError, match="not both"):
        with dask_client("tcp://127.0.0.1:1", 2):
            pass
    with pytest.raises(ValueError, match="local_cluster must be a positive integer"):
        with dask_client(local_cluster=0):
            pass
    with dask_client() as client:
        assert client is None


@pytest.mark.slow
def test_optimize_on_a_local_cluster_equals_serial(tmp_path):
    """Each generation's evaluations on two worker processes: the same run, byte for byte."""
    common = ["optimize", "--problem", "serial-parallel-3dof", "--algorithm", "moeed", "--evaluations", "300",
              "--pop-size", "20", "--second-pop-size", "20", "--eef", "0.5", "--seed", "4"]
    serial = CliRunner().invoke(app, common + ["--out", str(tmp_path / "serial")])
    assert serial.exit_code == 0, serial.output
    cluster = CliRunner().invoke(app, common + ["--out", str(tmp_path / "cluster"), "--local-cluster", "2"])
    assert cluster.exit_code == 0, cluster.output
    assert "dask cluster" in cluster.output
    for name in ("pareto.csv", "fronts.npz"):
        assert (tmp_path / "serial" / name).read_bytes() == (tmp_path / "cluster" / name).read_bytes(), name
    with open(tmp_path / "serial" / "history.csv") as a, open(tmp_path / "cluster" / "history.csv") as b:
        strip = lambda rows: [{k: v for k, v in r.items() if k != "elapsed_seconds"} for r in csv.DictReader(rows)]
        assert strip(a) == strip(b)
    both = CliRunner().invoke(app, common + ["--out", str(tmp_path / "x"), "--local-cluster", "2",
                                             "--scheduler", "tcp://127.0.0.1:1"])
    assert both.exit_code == 2 and "not both" in both.output


def test_compare_help_is_not_cut():
    result = CliRunner().invoke(app, ["compare", "--help"], terminal_width=80, env={"COLUMNS": "80"})
    assert result.exit_code == 0 and "…" not in result.output
    assert "--local-cluster" in result.output and "--scheduler" in result.output


# -- the reference-direction peers: C-TAEA, NSGA-III, MOEA/D (issue 19, point 3) ------------------
def test_reference_directions_are_the_largest_lattice_within_the_population():
    from math import comb

    from mechatron.algorithms.pymoo_peers import reference_directions

    for n_obj, pop_size, expected in ((2, 100, 100), (3, 100, 91), (5, 100, 70), (3, 20, 15), (3, 3, 3)):
        dirs = reference_directions(n_obj, pop_size)
        assert dirs.shape == (expected, n_obj), (n_obj, pop_size)
        np.testing.assert_allclose(dirs.sum(axis=1), 1.0)
        p = round(1 / np.min(dirs[dirs > 0]))  # the lattice's partitions: one more would exceed pop_size
        assert comb(p + n_obj - 1, n_obj - 1) == expected < pop_size + 1 <= comb(p + n_obj, n_obj - 1)
    with pytest.raises(ValueError, match="need n_obj >= 2"):
        reference_directions(1, 100)
    with pytest.raises(ValueError, match="pop_size must be an integer >= n_obj = 4"):
        reference_directions(4, 3)


@pytest.mark.parametrize("algorithm, problem", [("ctaea", "pymoo:zdt1"), ("ctaea", "pymoo:dtlz2"),
                                                ("nsga3", "pymoo:dtlz2"), ("moead", "pymoo:dtlz2")])
def test_peer_run_interrupted_and_resumed_is_identical(tmp_path, algorithm, problem):
    config = RunConfig(problem=problem, algorithm=algorithm, algorithm_options={"pop_size": 20}, evaluations=400,
                       seed=3, checkpoint_seconds=None, checkpoint_generations=3)
    start_run(config, tmp_path / "whole")

    def stop(row):
        if row["generation"] == 7:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        start_run(config, tmp_path / "cut", progress=stop)
    summary = resume_run(tmp_path / "cut")
    assert 400 <= summary.evaluations < 420 and summary.archive_size > 0
    for name in ("pareto.csv", "fronts.npz"):
        assert (tmp_path / "whole" / name).read_bytes() == (tmp_path / "cut" / name).read_bytes(), name
    n_obj = 3 if problem.endswith("dtlz2") else 2
    algorithm_object = config.engine_config().build(n_obj)
    assert len(algorithm_object.ref_dirs) == (15 if n_obj == 3 else 20)


def test_peers_are_refused_where_they_do_not_apply(tmp_path):
    with pytest.raises(ValueError, match="algorithm: pymoo's moead handles no constraints and the problem has 1; "
                                         "use ctaea or nsga3"):
        RunConfig(problem="pymoo:mw1", algorithm="moead", evaluations=400, seed=1).build_problem()
    RunConfig(problem="pymoo:mw1", algorithm="ctaea", evaluations=400, seed=1).build_problem()  # C-TAEA: constrained
    with pytest.raises(ValueError, match="algorithm: nsga3 needs two or more objectives"):
        RunConfig(problem="pymoo:sphere", algorithm="nsga3", evaluations=400, seed=1).build_problem()
    with pytest.raises(ValueError, match="pop_size must be an integer >= n_obj = 5"):
        RunConfig(problem="pymoo:dtlz2", problem_options={"n_obj": 5}, algorithm="nsga3",
                  algorithm_options={"pop_size": 4}, evaluations=400, seed=1).build_problem()
    with pytest.raises(ValueError, match=r"unknown option\(s\) 'n_neighbours' for moead; valid options: pop_size, "
                                         r"n_neighbors, prob_neighbor_mating"):
        run_configs("pymoo:dtlz2", parse_algorithms("moead:n_neighbours=5"), 1, 400)
    with pytest.raises(ValueError, match="moead handles no constraints"):  # before any run starts
        compare("pymoo:mw1", parse_algorithms("nsga2:pop_size=20,moead:pop_size=20"), 1, 200, tmp_path / "c",
                plots=False)
    assert not (tmp_path / "c" / "nsga2-pop_size=20").exists()


def test_peer_pickles_refer_only_to_the_listed_globals():
    """What a set-up peer's pickle refers to beyond NSGA-II's is in PEER_PICKLE_GLOBALS (for an allow-list)."""
    import io
    import pickle

    from pymoo.problems import get_problem

    from mechatron.algorithms.pymoo_engine import PymooConfig, PymooEngine
    from mechatron.algorithms.pymoo_peers import PEER_PICKLE_GLOBALS, PEERS

    def recorded(name, problem_name):
        seen = set()

        class Recorder(pickle.Unpickler):
            def find_class(self, module, attribute):
                seen.add(f"{module}.{attribute}")
                return super().find_class(module, attribute)

        problem = get_problem(problem_name)
        engine = PymooEngine(PymooConfig(name, {"pop_size": 12}, 200))
        state = engine.start(problem, 5)
        for _ in range(3):
            engine.step(state, problem)
        state.algorithm.problem = None
        Recorder(io.BytesIO(pickle.dumps(state.algorithm))).load()
        return {g for g in seen if not g.startswith("numpy")}

    base = recorded("nsga2", "zdt3")
    for name in PEERS:
        for problem_name in ("zdt3", "dtlz2"):
            extra = recorded(name, problem_name) - base
            assert extra <= PEER_PICKLE_GLOBALS, sorted(extra - PEER_PICKLE_GLOBALS)


def test_compare_tables_report_the_median_and_range_over_seeds(tmp_path):
    specs = parse_algorithms("nsga3:pop_size=20,moead:pop_size=20,ctaea:pop_size=20")
    result = compare("pymoo:dtlz2", specs, 3, 200, tmp_path / "c", plots=False)
    table = (tmp_path / "c" / "compare.md").read_text()
    assert "Median over seeds, and in brackets the range" in table
    for entry in result.summary:
        for col in ("hypervolume", "igd"):
            values = [r[col] for r in result.rows if r["algorithm"] == entry["algorithm"]]
            assert len(values) == 3 and len(set(values)) > 1  # the seeds differ
            assert entry[f"{col}_median"] == float(np.median(values))
            assert (entry[f"{col}_min"], entry[f"{col}_max"]) == (min(values), max(values))
        text = f"{entry['igd_median']:.4g} ({entry['igd_min']:.4g}–{entry['igd_max']:.4g})"
        assert f"| {entry['algorithm']} | 3/3 | " in table and text in table, entry["algorithm"]
    assert result.setup["normalisation"]["from"] == "reference front"  # DTLZ2's front is computed locally


# -- figures a newcomer could not read (issue 23) ------------------------------------------------
@pytest.mark.parametrize("span", [(0.012, 0.016), (0.012, 0.09), (1e-8, 1e-2)])
def test_log_tick_labels_of_fronts_do_not_run_together(span):
    from mechatron.plotting import plot_fronts

    F = np.column_stack([np.geomspace(*span, 12), np.geomspace(0.9, 0.03, 12)])
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = plot_fronts({"moeed": F})
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    for axis in (fig.axes[0].xaxis, fig.axes[0].yaxis):
        boxes = [t.get_window_extent(renderer) for t in axis.get_ticklabels(which="both")
                 if t.get_visible() and t.get_text()]
        assert len(boxes) >= 2, span  # the axis is still labelled
        boxes.sort(key=lambda b: (b.x0, b.y0))
        assert not any(a.overlaps(b) for k, a in enumerate(boxes) for b in boxes[k + 1:]), span


def test_a_zero_hypervolume_says_why():
    from mechatron.experiments.compare import hypervolume_notes
    from mechatron.plotting import plot_indicator

    rows = [{"algorithm": "moeed", "hypervolume": 0.4, "front_size": 9},
            {"algorithm": "nsga2", "hypervolume": 0.0, "front_size": 12},
            {"algorithm": "nsga2", "hypervolume": 0.0, "front_size": 3},
            {"algorithm": "gde3", "hypervolume": 0.0, "front_size": 0}]
    notes = hypervolume_notes(rows)
    assert notes == {"nsga2": "hypervolume 0: its 15 feasible designs lie outside the common box",
                     "gde3": "hypervolume 0: no feasible design"}
    curve = [(np.array([0, 100]), np.array([0.0, 0.0]))]
    fig = plot_indicator({"nsga2": curve, "gde3": curve}, notes=notes)
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["nsga2 (1 seeds; hypervolume 0: its 15 feasible designs lie outside the common box)",
                      "gde3 (1 seeds; hypervolume 0: no feasible design)"]
