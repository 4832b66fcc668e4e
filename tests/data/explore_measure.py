"""Times the explorer in headless chromium and writes the docs' screenshots.

    PYTHONPATH=src python tests/data/explore_measure.py [--screenshots docs] [--big RUN_DIR]

1. First page load with 5 runs of 1,000 designs: navigation until every point of the 5 fronts
   is drawn. The runs are copies of ``--big`` (a completed 3-DOF run; default the test fixture)
   whose pareto.csv is resampled to 1,000 rows with J1, J2 scaled by a per-run factor
   (timing only: they are not fronts).
2. Click to a full card (simulation included) once the kernel is compiled, on the fixture run.
"""

from __future__ import annotations

import argparse
import csv
import shutil
import socket
import statistics
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from playwright.sync_api import sync_playwright
from werkzeug.serving import make_server

from mechatron.explore import create_app

FIXTURE = Path(__file__).parent / "explore_run"


def serve(runs):
    app = create_app(runs)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = make_server("127.0.0.1", port, app.server, threaded=True)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return app, server, f"http://127.0.0.1:{port}/"


def big_runs(source: Path, out: Path, n_runs=5, n_rows=1000) -> list[Path]:
    with open(source / "pareto.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    j = [header.index("J1"), header.index("J2")]
    rng = np.random.default_rng(0)
    dirs = []
    for r in range(n_runs):
        d = out / f"run{r + 1}"
        d.mkdir(parents=True)
        for name in ("run.json", "history.csv"):
            shutil.copy(source / name, d / name)
        with open(d / "pareto.csv", "w", newline="") as handle:
            w = csv.writer(handle, lineterminator="\n")
            w.writerow(header)
            for k in rng.integers(0, len(body), n_rows):
                row = list(body[k])
                for c in j:
                    row[c] = repr(float(row[c]) * (1 + 0.2 * r) * rng.uniform(0.97, 1.03))
                w.writerow(row)
        dirs.append(d)
    return dirs


def wait_points(page, n):
    """Until the front's traces hold ``n`` points and are drawn (SVG points, or the WebGL canvas)."""
    page.wait_for_function(f"""() => {{
        const gd = document.querySelector('#front .js-plotly-plot');
        if (!gd || !gd._fullData) return false;
        const front = gd._fullData.filter(t => t.meta && t.meta.role === 'front');
        const total = front.reduce((s, t) => s + t._length, 0);
        const gl = front.some(t => t.type === 'scattergl');
        return total >= {n} && (gl ? !!gd.querySelector('canvas') : gd.querySelectorAll('path.point').length >= {n});
    }}""", timeout=120_000)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--screenshots", type=Path, default=None)
    parser.add_argument("--big", type=Path, default=FIXTURE)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", headless=True)
        runs = big_runs(args.big, Path(tmp) / "big")
        app, server, url = serve(runs)
        loads, busy = [], []
        for _ in range(args.repeats):
            page = browser.new_page(viewport={"width": 1500, "height": 1000})
            cdp = page.context.new_cdp_session(page)
            cdp.send("Performance.enable")
            t0 = time.perf_counter()
            page.goto(url)
            wait_points(page, 5000)
            loads.append(time.perf_counter() - t0)
            metrics = {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}
            busy.append(metrics["TaskDuration"])  # the page's main thread at work, s (CPU, not waiting)
            page.close()
        server.shutdown()
        print(f"first page load, 5 runs x 1,000 designs: median {statistics.median(loads):.2f} s "
              f"(min {min(loads):.2f}, max {max(loads):.2f}, {len(loads)} loads); the page's main thread "
              f"busy {statistics.median(busy):.2f} s of it (median)")

        run = Path(tmp) / "moeed-s1"
        shutil.copytree(FIXTURE, run)
        app, server, url = serve([run])
        page = browser.new_page(viewport={"width": 1500, "height": 1150})
        page.goto(url)
        wait_points(page, 1)
        n = page.evaluate("document.querySelectorAll('#front .scatterlayer .trace')[0]"
                          ".querySelectorAll('path.point').length")
        clicks = []
        for k in [int(v) for v in np.linspace(0, n - 1, args.repeats + 1)]:
            page.evaluate("() => document.querySelectorAll('.design-card button[title=\"close the card\"]')"
                          ".forEach(b => b.click())")
            page.wait_for_function("document.querySelectorAll('.design-card').length === 0")
            box = page.evaluate("""(k) => { const t = document.querySelector('#front .scatterlayer .trace');
                const r = t.querySelectorAll('path.point')[k].getBoundingClientRect();
                return [r.x + r.width / 2, r.y + r.height / 2]; }""", k)
            page.mouse.move(*box)
            t0 = time.perf_counter()
            page.mouse.click(*box)
            page.wait_for_selector(".design-card .card-graph .js-plotly-plot .scatterlayer", timeout=120_000)
            clicks.append(time.perf_counter() - t0)
        first, rest = clicks[0], clicks[1:]
        print(f"click to full card: first {first:.2f} s (compile if not yet warm), then median "
              f"{statistics.median(rest):.2f} s (max {max(rest):.2f}, {len(rest)} clicks)")
        if args.screenshots is not None:
            # two cards side by side, one with the robustness check, for the docs
            page.evaluate("() => document.querySelectorAll('.design-card button[title=\"close the card\"]')"
                          ".forEach(b => b.click())")
            for k in (int(n * 0.15), int(n * 0.8)):
                box = page.evaluate("""(k) => { const t = document.querySelector('#front .scatterlayer .trace');
                    const r = t.querySelectorAll('path.point')[k].getBoundingClientRect();
                    return [r.x + r.width / 2, r.y + r.height / 2]; }""", k)
                count = page.evaluate("document.querySelectorAll('.design-card').length")
                page.mouse.move(*box)
                page.mouse.click(*box)
                page.wait_for_function(f"document.querySelectorAll('.design-card .card-graph').length > {count}")
            page.locator(".design-card .robust-button").first.click()
            page.wait_for_selector(".design-card .robust-summary")
            page.wait_for_timeout(500)
            page.evaluate("window.scrollTo(0, 0)")
            page.wait_for_timeout(300)
            page.screenshot(path=str(args.screenshots / "explore-page.png"), full_page=True)
            page.locator(".design-card").first.screenshot(path=str(args.screenshots / "explore-card.png"))
            print("screenshots written to", args.screenshots)
        server.shutdown()
        browser.close()


if __name__ == "__main__":
    main()
