"""Memory of the explorer over N card requests on one run (open_card + card_layout, as a click does).

    PYTHONPATH=src python tests/data/explore_memory.py tests/data/explore_run 300

Prints the resident set size before and after, and the cards the server holds (docs/explore.md).
"""

import sys
import time

from mechatron.explore import create_app


def rss_mib() -> float:
    """This process's resident set size (MiB, from /proc)."""
    with open("/proc/self/status") as handle:
        for line in handle:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def main(run_dir: str, n: int) -> None:
    explorer = create_app([run_dir], warm=False).explorer
    F = explorer.runs[0].F
    explorer.card_layout(explorer.open_card(0, 0))  # compile the recording kernel first
    before, start = rss_mib(), time.perf_counter()
    for i in range(n):
        explorer.card_layout(explorer.open_card(0, i % len(F)))
    after = rss_mib()
    print(f"{n} cards: RSS {before:.0f} -> {after:.0f} MiB (+{after - before:.0f}), {len(explorer.cards)} cards held, "
          f"{time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))
