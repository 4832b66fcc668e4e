"""Fault figures of the run write path: kills during checkpoint writes, disk full, read-only directory.

Each trial starts a small run (``pymoo:zdt1``, MOEED, a checkpoint every generation) and breaks it at a
random moment of its writes, then resumes it to completion and compares ``pareto.csv``, ``fronts.npz``
and ``history.csv`` (``elapsed_seconds`` aside) with an uninterrupted run, byte for byte:

- ``kill``: a child process SIGKILLs itself at a random ``os.fsync`` / ``os.replace`` of the run directory
  (before or after the call, chosen at random; a fsync kill may first cut the temporary file in half);
- ``enospc`` / ``erofs``: the k-th atomic write (run.json included) raises ``OSError(ENOSPC)`` / ``OSError(EROFS)`` (a full disk,
  a directory remounted read-only; simulated: root ignores permissions and no small tmpfs is at hand);
  run.json must then say ``failed`` (never ``running``) and the error must name the file.

    PYTHONPATH=src python benchmarks/fault_checkpoint_writes.py --trials 25 --seed 1
"""

from __future__ import annotations

import argparse
import csv
import errno
import json
import os
import random
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

CONFIG = {"problem": "pymoo:zdt1", "evaluations": 1500, "seed": 1, "checkpoint_seconds": None,
          "checkpoint_generations": 1, "algorithm_options": {"pop_size": 20, "second_pop_size": 20}}

CHILD = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    from mechatron.experiments import RunConfig, start_run
    run, target, when, cut = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4] == "1"
    calls = [0]
    real_fsync, real_replace = os.fsync, os.replace

    def hit(after_call):
        calls[0] += 1
        if calls[0] == target and (when == "after") == after_call:
            os.kill(os.getpid(), signal.SIGKILL)

    def fsync(fd):
        name = os.readlink(f"/proc/self/fd/{fd}")
        if str(run) in name:
            if cut and calls[0] + 1 == target and name.endswith(".tmp") and when == "before":
                size = os.fstat(fd).st_size
                os.ftruncate(fd, size // 2)
            hit(False); real_fsync(fd); calls[0] -= 1; hit(True)
        else:
            real_fsync(fd)

    def replace(src, dst):
        if str(run) in str(dst):
            hit(False); real_replace(src, dst); calls[0] -= 1; hit(True)
        else:
            real_replace(src, dst)

    os.fsync, os.replace = fsync, replace
    start_run(RunConfig.from_dict(__CONFIG__), run)
""").replace("__CONFIG__", repr(CONFIG))


def _history(path: Path) -> list:
    with open(path, newline="") as handle:
        return [{k: v for k, v in row.items() if k != "elapsed_seconds"} for row in csv.DictReader(handle)]


def _same(run: Path, reference: Path) -> bool:
    return all((run / n).read_bytes() == (reference / n).read_bytes() for n in ("pareto.csv", "fronts.npz")) \
        and _history(run / "history.csv") == _history(reference / "history.csv")


def _count_writes(reference_dir: Path) -> tuple[int, int]:
    """(fsync + replace calls, atomic writes) of one uninterrupted run, to draw the moments from."""
    code = CHILD.replace("hit(False); real_fsync(fd); calls[0] -= 1; hit(True)", "calls[0] += 1; real_fsync(fd)") \
                .replace("hit(False); real_replace(src, dst); calls[0] -= 1; hit(True)",
                         "calls[0] += 1; real_replace(src, dst); open(os.environ['COUNT'], 'a').write('r')") \
                + "\nopen(os.environ['COUNT'], 'a').write('\\n' + str(calls[0]))\n"
    count = reference_dir.parent / "count.txt"
    subprocess.run([sys.executable, "-c", code, str(reference_dir), "0", "before", "0"], check=True,
                   env={**os.environ, "COUNT": str(count)})
    text = count.read_text()
    return int(text.rsplit("\n", 1)[1]), text.count("r")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=25, help="kills (and as many disk-full, read-only faults)")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    from mechatron.experiments import RunConfig, RunError, read_run_info, resume_run
    from mechatron.experiments import runner

    rng = random.Random(args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        reference = tmp / "reference"
        started = time.perf_counter()
        n_calls, n_writes = _count_writes(reference)
        print(f"uninterrupted run: {n_calls} fsync/replace calls, {n_writes} atomic writes, "
              f"{time.perf_counter() - started:.1f} s", flush=True)
        results = {"kill": [], "enospc": [], "erofs": []}
        for k in range(args.trials):
            run = tmp / f"kill{k}"
            target, when, cut = rng.randint(1, n_calls), rng.choice(["before", "after"]), rng.random() < 0.5
            process = subprocess.run([sys.executable, "-c", CHILD, str(run), str(target), when, str(int(cut))])
            killed = process.returncode == -9
            try:
                resume_run(run)
                ok = _same(run, reference)
            except RunError as error:
                ok, killed = False, f"{killed}: {error}"
            results["kill"].append(ok)
            print(f"kill {k}: at call {target}/{n_calls} {when}{' (temporary cut)' if cut and when == 'before' else ''}, "
                  f"killed={killed}, identical={ok}", flush=True)
        real_bytes, real_json = runner.write_bytes_atomic, runner.write_json_atomic
        for kind, code in (("enospc", errno.ENOSPC), ("erofs", errno.EROFS)):
            for k in range(args.trials):
                run, target, seen = tmp / f"{kind}{k}", rng.randint(1, n_writes), []

                def broken(real):
                    def write(path, data):
                        seen.append(path)
                        if len(seen) == target:
                            raise OSError(code, os.strerror(code))
                        real(path, data)
                    return write

                runner.write_bytes_atomic, runner.write_json_atomic = broken(real_bytes), broken(real_json)
                message = ""
                try:
                    runner.start_run(RunConfig.from_dict(CONFIG), run)
                except RunError as error:
                    message = str(error)
                finally:
                    runner.write_bytes_atomic, runner.write_json_atomic = real_bytes, real_json
                info = json.loads((run / "run.json").read_text()) if (run / "run.json").exists() else {}
                named = str(seen[target - 1]) in message if len(seen) >= target else False
                status = info.get("status")
                if not info and named:  # the very first run.json: nothing was started; start it again
                    runner.start_run(RunConfig.from_dict(CONFIG), run)
                    status = "failed"  # (nothing to mark; the error named run.json)
                else:
                    resume_run(run)
                ok = _same(run, reference) and named and status == "failed"
                results[kind].append(ok)
                print(f"{kind} {k}: at write {target}/{n_writes} ({Path(seen[target - 1]).name if named else '?'}), "
                      f"run.json {status}, file named {named}, identical after resume {_same(run, reference)}",
                      flush=True)
        for kind, oks in results.items():
            print(f"{kind}: {sum(oks)}/{len(oks)} resumed byte-identical with every check passing")


if __name__ == "__main__":
    main()
