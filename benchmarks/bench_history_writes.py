"""What a checkpoint's history costs late in a long run: encoded whole each time, or row by row once.

    python benchmarks/bench_history_writes.py [--rows 6575] [--new 100] [--repeats 5]

A MOEED run on ZDT1 (a few generations through the runner) gives real history rows; they are
replicated up to ``--rows`` (the paper-1 demo's history at its end). Each checkpoint writes
``history.csv`` and the checkpoint's tree; timed here: encoding the whole history (as before
:class:`mechatron.experiments.historyfiles.HistoryEncoder`) against the encoder after ``--new``
rows were added since its last write. Prints best-of-``--repeats`` seconds and checks the bytes equal.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from mechatron.experiments import RunConfig, start_run
from mechatron.experiments.checkpoints import _checkpoint_bytes, load_checkpoint
from mechatron.experiments.historyfiles import HistoryEncoder
from mechatron.experiments.runfiles import _csv_bytes


def whole(config, state, history) -> tuple[bytes, bytes]:
    columns = []
    for row in history:
        columns.extend(k for k in row if k not in columns and k != "elapsed_seconds")
    columns.append("elapsed_seconds")
    csv = _csv_bytes(columns, ([row.get(k) for k in columns] for row in history))
    return csv, _checkpoint_bytes(config, state, history, 1.0, [], 1.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=6575)
    parser.add_argument("--new", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        config = RunConfig(problem="pymoo:zdt1", evaluations=2000, seed=1, checkpoint_seconds=None,
                           checkpoint_generations=5)
        start_run(config, Path(tmp) / "run")
        saved = load_checkpoint(Path(tmp) / "run" / "checkpoint.npz")
    rows = saved["history"]
    history = [dict(rows[k % len(rows)], generation=k) for k in range(args.rows)]
    state = saved["state"]
    old, new = [], []
    for _ in range(args.repeats):
        start = time.perf_counter()
        csv_old, tree_old = whole(config, state, history)
        old.append(time.perf_counter() - start)
        encoder = HistoryEncoder()
        encoder.csv_bytes(history[: -args.new]), encoder.json_text(history[: -args.new])  # the writes before
        start = time.perf_counter()
        csv_new = encoder.csv_bytes(history)
        tree_new = _checkpoint_bytes(config, state, history, 1.0, [], 1.0, history_json=encoder.json_text(history))
        new.append(time.perf_counter() - start)
        assert csv_new == csv_old and tree_new == tree_old, "the encoder's bytes differ"
    print(f"history of {len(history)} rows ({len(rows[0])} columns), {args.new} new since the last checkpoint; "
          f"best of {args.repeats}:")
    print(f"  encoded whole       {min(old):.4f} s")
    print(f"  row by row, once    {min(new):.4f} s   ({min(old) / min(new):.1f}x)")
    print("  bytes: equal")


if __name__ == "__main__":
    main()
