"""``mechatron compare``: several algorithms on one problem, the same budget and seeds for all.

Each (algorithm, seed) is an ordinary resumable run directory ``OUT/<label>/seed-<s>``
(:func:`mechatron.experiments.paper1.run_one`: started, or resumed, a complete one reused; a
directory holding another configuration is an error), so ``explore``/``resume`` open them. Seeds are ``1 .. n_seeds``. Whole runs may go to
a Dask cluster as tasks (``client``); every run is deterministic, so the table is the same.

Indicators (:func:`indicators`), over each run's final front (its ``pareto.csv``: MOEED/MODE's
archive, pymoo's feasible non-dominated ``opt``):

- hypervolume of the front normalised by a *common* box: ideal ``z*`` and nadir ``z^nad`` of
  the non-dominated union of every run's final front (or of the reference front where one
  exists), ``f' = (f - z*) / (z^nad - z*)``, reference point ``(1.1, ..., 1.1)``; so 1.0 is
  about the union's hypervolume and an empty front scores 0;
- IGD against the reference front where one exists (pymoo test problems' ``pareto_front()``),
  in the same normalised objectives; none for a run without a feasible design (its medians are
  over the runs that have one, and "runs with feasible" says how many);
- evaluations to the first feasible design: the evaluations of the first generation whose
  front (archive) is non-empty (generation granularity, the same rule for every algorithm);
- front size, evaluations spent and wall time (``run.json``; the machine may be shared).

Writes ``OUT/compare.csv`` (one row per run), ``OUT/compare.md`` (medians over seeds with
their range, lowest to highest, and the per-run table; ``compare.json``'s summary also
holds means and standard deviations), ``OUT/compare.json`` (the set-up and the
reference point), ``OUT/fronts.png`` (each algorithm's filtered front over its seeds; two
objectives) and ``OUT/hypervolume.png`` (hypervolume against evaluations, mean over seeds,
from each run's ``fronts.npz``). This module imports neither the command line nor, until
the plots are drawn, plotting.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mechatron.algorithms.pymoo_peers import PEERS
from mechatron.experiments.paper1 import run_one
from mechatron.experiments.runner import RunConfig, RunFileError, load_front, read_fronts, read_history, read_run_info
from mechatron.io import write_bytes_atomic, write_json_atomic
from mechatron.metrics import filtered_front, hypervolume, igd

REFERENCE_MARGIN = 1.1  # the hypervolume reference point, in normalised objectives


@dataclass(frozen=True)
class AlgorithmSpec:
    """One entry of ``--algorithms``: an algorithm name and its options (``name:key=value:...``)."""

    name: str
    options: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        """Directory and table label: ``name`` or ``name-key=value-...`` (options sorted)."""
        parts = [self.name] + [f"{k}={_format(v)}" for k, v in sorted(self.options.items())]
        return re.sub(r"[^A-Za-z0-9_.=+-]", "_", "-".join(parts))


def _format(value) -> str:
    return value if isinstance(value, str) else json.dumps(value, separators=(",", ":"))


def _value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_algorithms(text: str) -> list[AlgorithmSpec]:
    """``"moeed:preset=improved:eef=0.5,mode,nsga2:pop_size=50"`` -> specs.

    Entries are separated by ``,``; an entry's options follow its name, each ``:key=value``
    (values read as JSON where they parse, e.g. ``0.5``, ``[0.3,0.9]``, else as strings).
    ValueError naming the malformed entry. Names and options are checked by :class:`RunConfig`.
    """
    if not isinstance(text, str) or not text.strip():
        raise ValueError("algorithms: give at least one algorithm, e.g. 'moeed,mode,nsga2,gde3'")
    specs = []
    for entry in (e.strip() for e in re.split(r",(?![^\[]*\])", text)):  # commas inside [..] stay
        if not entry:
            raise ValueError(f"algorithms: empty entry in {text!r}")
        name, *options = entry.split(":")
        parsed = {}
        for option in options:
            key, sep, value = option.partition("=")
            if not sep or not key or not value:
                raise ValueError(f"algorithms: option {option!r} of {name!r} must read key=value")
            if key in parsed:
                raise ValueError(f"algorithms: option {key!r} given twice for {name!r}")
            parsed[key] = _value(value)
        specs.append(AlgorithmSpec(name.strip().lower(), parsed))
    labels = [s.label for s in specs]
    if len(set(labels)) != len(labels):
        raise ValueError(f"algorithms: the same algorithm and options appear twice in {text!r}")
    return specs


def run_configs(problem: str, specs: list[AlgorithmSpec], n_seeds: int, evaluations: int,
                problem_options: dict | None = None, checkpoint_seconds: float | None = 60.0) -> dict:
    """``{(label, seed): RunConfig}`` for every algorithm and seed ``1 .. n_seeds`` (all checked first)."""
    if isinstance(n_seeds, bool) or not isinstance(n_seeds, int) or n_seeds < 1:
        raise ValueError(f"seeds must be a positive integer (runs per algorithm), got {n_seeds!r}")
    configs = {}
    for spec in specs:
        for seed in range(1, n_seeds + 1):
            configs[(spec.label, seed)] = RunConfig(
                problem=problem, problem_options=dict(problem_options or {}), algorithm=spec.name,
                algorithm_options=dict(spec.options), evaluations=evaluations, seed=seed,
                checkpoint_seconds=checkpoint_seconds)
    return configs


def run_dir(out: Path, label: str, seed: int) -> Path:
    return Path(out) / label / f"seed-{seed}"


class _DownloadRefused(Exception):
    """pymoo asked for a front it would download (nothing is fetched)."""


def _refuse_download(*args, **kwargs):
    raise _DownloadRefused(f"pymoo front {'/'.join(map(str, args))} would be downloaded")


def reference_front(config: RunConfig) -> np.ndarray | None:
    """The true front of a pymoo test problem where pymoo computes it locally (``pareto_front()``), else
    None: a front pymoo would download (``pymoo.util.remote.Remote``, e.g. MW5, MW7, MW9-11, MW13-14)
    is never fetched, so those problems get the union's normalisation and no IGD."""
    if not config.problem.startswith("pymoo:"):
        return None
    from pymoo.util.remote import Remote

    remote = Remote.get_instance()
    remote.load = _refuse_download  # this instance only, undone below
    try:
        front = config.build_problem().pareto_front()
    except Exception:  # pymoo raises for problems without a known front; _DownloadRefused
        return None
    finally:
        del remote.load
    return None if front is None or np.size(front) == 0 else np.asarray(front, dtype=float)


def _first_feasible(out: Path) -> int | None:
    """Evaluations of the first generation of ``out``'s history with a non-empty front, or None."""
    for row in read_history(out):
        if (row.get("archive_size") or 0) > 0:
            return int(row["evaluations"])
    return None


def _recorded(out: Path, info: dict, group: str, key: str):
    """``info[group][key]`` of ``out``'s run.json (checked by :func:`read_run_info`), or RunFileError if absent."""
    value = (info.get(group) or {}).get(key)
    if value is None:
        raise RunFileError(f"{out / 'run.json'}: '{group}.{key}' is missing; it was left untouched")
    return value


def indicators(fronts: dict, reference: np.ndarray | None) -> dict:
    """The normalisation and indicator functions shared by every run (module docstring).

    ``fronts`` ``{key: F (n, m)}``; returns ``{"ideal", "nadir", "reference_point", "hv", "igd"}``
    with ``hv(F)`` and ``igd(F)`` (None without a reference front) callables.
    """
    basis = reference if reference is not None else filtered_front(*fronts.values())
    if len(basis) == 0:
        m = next(iter(fronts.values())).shape[1]
        ideal, nadir = np.zeros(m), np.ones(m)
    else:
        ideal, nadir = basis.min(axis=0), basis.max(axis=0)
    span = np.where(nadir > ideal, nadir - ideal, 1.0)
    point = np.full(len(ideal), REFERENCE_MARGIN)

    def normalise(F):
        return (np.asarray(F, dtype=float).reshape(-1, len(ideal)) - ideal) / span

    def hv(F):
        return hypervolume(normalise(F), point) if len(F) else 0.0

    def igd_of(F):
        if reference is None:
            return None
        return igd(normalise(F), normalise(reference)) if len(F) else None  # no feasible design: no IGD

    return {"ideal": ideal, "nadir": nadir, "reference_point": point, "hv": hv,
            "igd": igd_of if reference is not None else None}


@dataclass
class Comparison:
    """What :func:`compare` produced: one row per run, the summary per algorithm, the files."""

    rows: list[dict]
    summary: list[dict]
    setup: dict
    paths: dict


def compare(problem: str, specs: list[AlgorithmSpec], n_seeds: int, evaluations: int, out: str | os.PathLike,
            problem_options: dict | None = None, client=None, plots: bool = True, progress=None) -> Comparison:
    """Run (or resume) every (algorithm, seed) into ``out`` and tabulate them (module docstring).

    ``client``: a ``distributed.Client``; each run is then one task (the run directories must be
    on a file system the workers share). ``progress(label, seed, summary)`` after each run.
    """
    out = Path(out)
    configs = run_configs(problem, specs, n_seeds, evaluations, problem_options)
    for spec in specs:  # an algorithm that does not apply to the problem (e.g. MOEA/D, constrained) before any run
        if spec.name in PEERS:
            configs[(spec.label, 1)].build_problem()
    out.mkdir(parents=True, exist_ok=True)
    keys = list(configs)
    dirs = [run_dir(out, label, seed) for label, seed in keys]
    if client is None:
        for key, d in zip(keys, dirs):
            summary = run_one(configs[key], d)
            if progress is not None:
                progress(*key, summary)
    else:  # one task per run; a finished one is reported as it comes
        from distributed import as_completed

        futures = client.map(run_one, [configs[k] for k in keys], dirs, pure=False)
        where = {f.key: k for f, k in zip(futures, keys)}
        for future in as_completed(futures):
            summary = future.result()
            if progress is not None:
                progress(*where[future.key], summary)
    return tabulate(out, configs, dirs, plots=plots)


def tabulate(out: Path, configs: dict, dirs: list[Path], plots: bool = True) -> Comparison:
    """The tables and plots of finished runs (see :func:`compare`)."""
    keys = list(configs)
    first = configs[keys[0]]
    finals = {k: load_front(d)[0] for k, d in zip(keys, dirs)}
    names = load_front(dirs[0])[1]
    reference = reference_front(first)
    ind = indicators(finals, reference)
    rows = []
    curves: dict[str, list] = {}
    for key, d in zip(keys, dirs):
        label, seed = key
        info = read_run_info(d)
        F = finals[key]
        evals, snaps = read_fronts(d, len(names))
        curves.setdefault(label, []).append((evals, np.array([ind["hv"](S) for S in snaps])))
        rows.append({"algorithm": label, "seed": seed, "hypervolume": ind["hv"](F),
                     "igd": ind["igd"](F) if ind["igd"] else None,
                     "first_feasible_evaluations": _first_feasible(d), "front_size": len(F),
                     "evaluations": _recorded(d, info, "summary", "evaluations"),
                     "wall_seconds": float(_recorded(d, info, "timings", "elapsed_seconds")),
                     "run_dir": os.path.relpath(d, out)})
    summary = []
    for label in dict.fromkeys(k[0] for k in keys):
        mine = [r for r in rows if r["algorithm"] == label]
        entry = {"algorithm": label, "runs": len(mine),
                 "runs_with_feasible": sum(r["front_size"] > 0 for r in mine)}
        for col in ("hypervolume", "igd", "first_feasible_evaluations", "front_size", "wall_seconds"):
            entry.update(_spread(col, [r[col] for r in mine if r[col] is not None]))
        summary.append(entry)
    setup = {"problem": first.problem, "problem_options": first.problem_options, "evaluations": first.evaluations,
             "seeds": sorted({k[1] for k in keys}), "objective_names": names,
             "algorithms": {k[0]: {"algorithm": configs[k].algorithm, "options": configs[k].algorithm_options}
                            for k in keys},
             "normalisation": {"ideal": ind["ideal"].tolist(), "nadir": ind["nadir"].tolist(),
                               "from": "reference front" if reference is not None else
                               "non-dominated union of every run's final front"},
             "hypervolume_reference_point": ind["reference_point"].tolist()}
    paths = {"csv": out / "compare.csv", "markdown": out / "compare.md", "json": out / "compare.json"}
    write_bytes_atomic(paths["csv"], _csv(rows))
    write_bytes_atomic(paths["markdown"], _markdown(setup, summary, rows).encode("utf-8"))
    write_json_atomic(paths["json"], {"setup": setup, "summary": summary, "runs": rows})
    if plots:
        from mechatron.plotting import plot_fronts, plot_indicator

        if len(names) == 2:
            by_label = {label: filtered_front(*[finals[k] for k in keys if k[0] == label]) for label in curves}
            paths["fronts"] = out / "fronts.png"
            plot_fronts(by_label, path=paths["fronts"], labels=names,
                        title=f"{first.problem}: each algorithm's front over its seeds")
        paths["hypervolume"] = out / "hypervolume.png"
        plot_indicator(curves, path=paths["hypervolume"], ylabel="normalised hypervolume",
                       title=f"{first.problem}: hypervolume against evaluations (mean over seeds)",
                       notes=hypervolume_notes(rows))
    return Comparison(rows, summary, setup, paths)


def _spread(name: str, values: list) -> dict:
    """``{name}_median``, ``_min``, ``_max`` (the spread over seeds), ``_mean`` and ``_std`` of ``values``
    (None where there are none; the standard deviation needs two)."""
    have = len(values) > 0
    return {f"{name}_median": float(np.median(values)) if have else None,
            f"{name}_min": float(np.min(values)) if have else None,
            f"{name}_max": float(np.max(values)) if have else None,
            f"{name}_mean": float(np.mean(values)) if have else None,
            f"{name}_std": float(np.std(values)) if len(values) > 1 else None}


def median_and_range(row: dict, name: str, digits: int = 4) -> str:
    """``"median (min-max)"`` of the summary ``row``'s column ``name`` over seeds; ``-`` without values."""
    median, low, high = row[f"{name}_median"], row[f"{name}_min"], row[f"{name}_max"]
    if median is None:
        return "-"
    text = f"{median:.{digits}g}"
    return text if low == high else f"{text} ({low:.{digits}g}–{high:.{digits}g})"


def hypervolume_notes(rows: list[dict]) -> dict[str, str]:
    """{algorithm: why its hypervolume is 0} for the algorithms whose every run scores 0:
    no feasible design, or feasible designs all outside the common box (dominated by none of
    its reference point)."""
    notes = {}
    for label in dict.fromkeys(r["algorithm"] for r in rows):
        mine = [r for r in rows if r["algorithm"] == label]
        if any(r["hypervolume"] > 0 for r in mine):
            continue
        feasible = sum(r["front_size"] for r in mine)
        notes[label] = (f"hypervolume 0: its {feasible} feasible designs lie outside the common box" if feasible
                        else "hypervolume 0: no feasible design")
    return notes


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _csv(rows: list[dict]) -> bytes:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(list(rows[0]))
    for row in rows:
        writer.writerow([_cell(v) for v in row.values()])
    return buffer.getvalue().encode("utf-8")


def _markdown(setup: dict, summary: list[dict], rows: list[dict]) -> str:
    lines = [f"# {setup['problem']}: {setup['evaluations']:,} evaluations, seeds {setup['seeds']}", "",
             f"Problem options: `{json.dumps(setup['problem_options'])}`. Hypervolume of the front normalised by "
             f"ideal {np.round(setup['normalisation']['ideal'], 6).tolist()} and nadir "
             f"{np.round(setup['normalisation']['nadir'], 6).tolist()} (the {setup['normalisation']['from']}), "
             f"reference point {setup['hypervolume_reference_point']}. Median over seeds, and in brackets the "
             f"range (lowest–highest) where the seeds differ.", "",
             "| algorithm | runs with feasible | hypervolume | IGD | evaluations to first feasible | front size "
             "| wall time (s) |", "|---|---|---|---|---|---|---|"]
    for s in summary:
        lines.append(f"| {s['algorithm']} | {s['runs_with_feasible']}/{s['runs']} | "
                     f"{median_and_range(s, 'hypervolume')} | {median_and_range(s, 'igd')} | "
                     f"{median_and_range(s, 'first_feasible_evaluations', 6)} | {median_and_range(s, 'front_size')} | "
                     f"{median_and_range(s, 'wall_seconds', 3)} |")
    lines += ["", "| algorithm | seed | hypervolume | IGD | first feasible | front size | evaluations | wall (s) |",
              "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        igd_text = "-" if r["igd"] is None else f"{r['igd']:.4g}"
        first = "-" if r["first_feasible_evaluations"] is None else f"{r['first_feasible_evaluations']:,}"
        lines.append(f"| {r['algorithm']} | {r['seed']} | {r['hypervolume']:.4g} | {igd_text} | {first} | "
                     f"{r['front_size']} | {r['evaluations']:,} | {r['wall_seconds']:.1f} |")
    return "\n".join(lines) + "\n"
