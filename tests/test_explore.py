"""``mechatron explore``: run reading (live, partial files), picks, cards, the CLI, and the page in
a real headless browser (Debian's chromium driven by Playwright; the test fails without it).

The browser test uses ``tests/data/explore_run``: a real MOEED run on serial-parallel-3dof
(30,000 evaluations, seed 1; made by ``tests/data/make_explore_run.py``), its run.json,
history.csv and pareto.csv (158 designs) as the runner wrote them.
"""

from __future__ import annotations

import csv
import json
import shutil
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mechatron.cli import app as cli_app
from mechatron.experiments import RunConfig, start_run
from mechatron.explore import create_app
from mechatron.explore.runs import RunView, mcdm_picks, parse_weights, read_csv_table

FIXTURE = Path(__file__).parent / "data" / "explore_run"
CHROMIUM = "/usr/bin/chromium"


def pareto_rows(run: Path) -> tuple[list[str], list[dict]]:
    with open(run / "pareto.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    return list(rows[0].keys()), rows


@pytest.fixture()
def fixture_run(tmp_path) -> Path:
    out = tmp_path / "moeed-s1"
    shutil.copytree(FIXTURE, out)
    return out


# -- reading runs ---------------------------------------------------------------------------
def test_read_csv_table_tolerates_a_file_being_written():
    text = "a,b\n1,2\n3,4\n5,"  # the last line is being written
    header, table = read_csv_table(text)
    assert header == ["a", "b"] and table.tolist() == [[1, 2], [3, 4]]
    header, table = read_csv_table("a,b\n1,2\n3\nx,4\n6,7\n")  # short and unparsable rows dropped
    assert table.tolist() == [[1, 2], [6, 7]]
    assert read_csv_table("")[0] == [] and read_csv_table("a,b\n")[1].shape == (0, 2)
    assert read_csv_table("a,b")[0] == []  # the header itself is still being written


def test_the_fixture_front_is_pareto_csv(fixture_run):
    view = RunView(fixture_run)
    _, rows = pareto_rows(fixture_run)
    assert view.status == "complete" and view.message == "" and view.source == "pareto.csv"
    assert view.F.tolist() == [[float(r["J1"]), float(r["J2"])] for r in rows]
    assert view.X.shape == (len(rows), 64) and view.history["generation"][-1] == 205


def test_live_run_is_followed_from_its_checkpoints(tmp_path):
    out = tmp_path / "live"
    view = RunView(out)
    assert "not a directory" in view.message
    seen = []

    def progress(row):  # called after each generation, once its checkpoint (if any) is on disk
        view.refresh()
        seen.append((view.status, len(view.F), view.source, row["archive_size"]))

    config = RunConfig(problem="pymoo:zdt1", algorithm="moeed", evaluations=1500, seed=2, checkpoint_generations=5,
                       checkpoint_seconds=None, algorithm_options={"pop_size": 20, "second_pop_size": 20})
    start_run(config, out, progress=progress)
    live = [s for s in seen if "live" in s[2]]
    assert live and all(status == "running" for status, *_ in live)
    # the front shown is the archive of the last checkpoint: at checkpoint generations it is the archive then
    assert any(n == size and n > 0 for _, n, _, size in live)
    assert view.refresh() and view.status == "complete" and view.source == "pareto.csv"
    assert len(view.F) == seen[-1][3]

    # a half-written or damaged file never breaks the view: it keeps what it had and says why
    before = view.F.copy()
    info = json.loads((out / "run.json").read_text())
    info["status"] = "running"
    (out / "run.json").write_text(json.dumps(info))
    (out / "front_live.npz").write_bytes((out / "front_live.npz").read_bytes()[:100])
    (out / "history.csv").write_text((out / "history.csv").read_text()[:-7])
    assert view.refresh()
    assert "front_live.npz is malformed" in view.message and np.array_equal(view.F, before)
    (out / "run.json").write_text(json.dumps(info)[:50])
    assert view.refresh() and "could not be read just now" in view.message and view.status == "running"


def test_bad_run_directories_say_what_is_wrong(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "corrupt").mkdir()
    (tmp_path / "corrupt" / "run.json").write_text("{not json")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("hello")
    (tmp_path / "nopareto").mkdir()
    shutil.copy(FIXTURE / "run.json", tmp_path / "nopareto" / "run.json")
    messages = {name: RunView(tmp_path / name).message for name in ("empty", "corrupt", "other", "nopareto", "absent")}
    assert "is empty (run.json is missing)" in messages["empty"]
    assert "corrupt or not a run description" in messages["corrupt"]
    assert "holds no run" in messages["other"]
    assert "pareto.csv is missing" in messages["nopareto"]
    assert "not a directory" in messages["absent"]
    app = create_app([tmp_path / n for n in messages], warm=False)
    layout = json.dumps(app.server.test_client().get("/_dash-layout").get_json())
    for message in messages.values():
        assert json.dumps(message)[1:-1] in layout


def test_cli_refuses_missing_directories(tmp_path):
    result = CliRunner().invoke(cli_app, ["explore", str(tmp_path / "nope")])
    assert result.exit_code == 2 and "no run directory" in result.output and "Traceback" not in result.output
    result = CliRunner().invoke(cli_app, ["explore"])
    assert result.exit_code == 2 and "--demo" in result.output
    result = CliRunner().invoke(cli_app, ["explore", str(tmp_path), "--port", "0"])
    assert result.exit_code == 2 and "--port must be in 1..65535" in result.output


def test_only_run_files_are_served(fixture_run, tmp_path):
    (tmp_path / "secret.txt").write_text("secret")
    client = create_app([fixture_run], warm=False).server.test_client()
    assert client.get("/files/0/pareto.csv").data == (fixture_run / "pareto.csv").read_bytes()
    for url in ("/files/0/../secret.txt", "/files/0/%2e%2e/secret.txt", "/files/0/..%2fsecret.txt",
                "/files/0/checkpoint.npz", "/files/1/run.json", "/files/-1/run.json", "/files/0//etc/passwd"):
        response = client.get(url)
        assert response.status_code == 404 and b"secret" not in response.data, url
    for url in (f"/{tmp_path / 'secret.txt'}", "/../secret.txt", f"/_dash-component-suites/{tmp_path}/secret.txt"):
        assert b"secret" not in client.get(url).data, url  # Dash's page or a 404, never the file


def test_mcdm_picks():
    F = np.array([[0.0, 1.0], [0.1, 0.2], [0.2, 0.15], [1.0, 0.0], [0.5, 0.1]])
    picks = mcdm_picks(F, np.array([0.5, 0.5]))
    assert picks["pseudo-weights 0.5, 0.5"] == [1] or picks["pseudo-weights 0.5, 0.5"] == [2]
    assert mcdm_picks(F, np.array([1.0, 0.0]))["pseudo-weights 1, 0"] == [0]  # all weight on J1: its minimum
    assert "knee" in picks and 1 in picks["knee"]
    assert mcdm_picks(F[:1]) == {} and mcdm_picks(F[:, :1]) == {}
    with pytest.raises(ValueError, match="pseudo-weights: give 2"):
        parse_weights("1, x", 2)
    with pytest.raises(ValueError, match="non-negative"):
        parse_weights("-1, 2", 2)
    assert parse_weights("1, 3", 2).tolist() == [0.25, 0.75]


def test_card_views_of_each_problem():
    """The hook's default works for a user's own system; the 3-DOF and five-bar draw their links."""
    import mechatron.examples.one_link_arm  # noqa: F401 (registers "one-link-arm")
    from mechatron.problems import get_problem

    for name, links in (("one-link-arm", 0), ("five-bar", 1), ("serial-parallel-3dof", 1)):
        problem = get_problem(name)
        x = (problem.xl + problem.xu) / 2
        result = problem.simulate(x[None], record=True)
        views = problem.card_views(x, result)
        kinds = [v["kind"] for v in views]
        assert "table" in kinds and kinds.count("lines") >= 2, name
        titles = " | ".join(v["title"] for v in views)
        assert ("link outlines" in titles) == bool(links), name
        inputs = next(v for v in views if v["title"] == "inputs against their limits")
        assert len(inputs["series"]) == problem.closed_loop.n_inputs
        assert {h["y"] for h in inputs["hlines"]} == {s * v for v in problem.settings.input_limit for s in (1, -1)}
    assert "end-effector path" in views[0]["title"] or "path" in views[0]["title"]


def test_robustness_card_is_table5_simulated_as_one_batch():
    """The card's robustness check: each of Table 5's 20 cases equals a simulation of the design
    from that perturbed start, taken alone."""
    import dataclasses

    import mechatron.examples.one_link_arm  # noqa: F401 (registers "one-link-arm")
    from mechatron.experiments.paper1 import initial_state_perturbations
    from mechatron.explore.cards import robustness
    from mechatron.problems import get_problem

    problem = get_problem("one-link-arm")
    problem.settings = dataclasses.replace(problem.settings, initial_state=(0.3, 0.0, 0.0))
    x = (problem.xl + problem.xu) / 2
    summary = robustness(problem, x)
    assert len(summary["cases"]) == 20
    for case, (factor, state) in zip(summary["cases"], initial_state_perturbations(problem.settings.initial_state)):
        alone = dataclasses.replace(problem.settings, initial_state=tuple(state))
        direct = get_problem("one-link-arm")
        direct.settings = alone
        r = direct.simulate(x[None])
        assert case["factor"] == pytest.approx(factor)
        assert case["status"] == r.status[0]
        assert case["objectives"] == [float(v) for v in r.objectives[0]]
    assert sum(summary["statuses"].values()) == 20


def test_a_users_own_system_gets_cards(tmp_path):
    """A run on the extending guide's one-link arm (registered by importing its module): its
    cards come from the default hook, with no change to the explorer; the export names it."""
    import mechatron.examples.one_link_arm  # noqa: F401 (registers "one-link-arm")

    config = RunConfig(problem="one-link-arm", algorithm="moeed", evaluations=400, seed=1, checkpoint_seconds=None,
                       algorithm_options={"pop_size": 20, "second_pop_size": 20})
    start_run(config, tmp_path / "arm")
    app = create_app([tmp_path / "arm"], warm=False)
    run = app.explorer.runs[0]
    assert len(run.F) > 0, run.message
    cid = app.explorer.open_card(0, 0)
    card = app.explorer.cards[cid]
    assert card["error"] == "" and card["summary"]["status"] == "feasible"
    assert [(n, rec) for n, rec, _ in card["objectives"]] == list(zip(["ISE", "effort"], run.F[0].tolist()))
    assert [sim for *_, sim in card["objectives"]] == pytest.approx(run.F[0].tolist(), rel=1e-12)
    assert [v["title"] for v in card["views"]] == ["y1 over time", "inputs against their limits", "design variables"]
    # a live front re-read since the page was drawn: the member is found by its objectives
    assert app.explorer.cards[app.explorer.open_card(0, len(run.F) - 1, run.F[0].tolist())]["k"] == 0
    with pytest.raises(IndexError, match="left the front"):
        app.explorer.open_card(0, 0, [-1.0, -1.0])
    name, text = app.explorer.design_file(cid)
    design = json.loads(text)
    assert design["problem"] == "one-link-arm" and design["x"] == run.X[0].tolist() and name.endswith(".json")


# -- the page in a real browser --------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def served(fixture_run):
    from werkzeug.serving import make_server

    app = create_app([fixture_run], refresh_ms=1000)
    server = make_server("127.0.0.1", _free_port(), app.server, threaded=True)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_port}/", fixture_run
    server.shutdown()


def _launch(p):
    assert Path(CHROMIUM).exists(), f"Debian's chromium is needed at {CHROMIUM}: apt-get install -y chromium"
    return p.chromium.launch(executable_path=CHROMIUM, headless=True)


@pytest.mark.slow
def test_page_follows_a_run_being_written(tmp_path):
    """The page redraws as the run's files land: first no front (a run before its first
    checkpoint, a half-written history), then, once pareto.csv and the final run.json are
    there, every point."""
    from playwright.sync_api import sync_playwright
    from werkzeug.serving import make_server

    out = tmp_path / "live"
    out.mkdir()
    info = json.loads((FIXTURE / "run.json").read_text())
    (out / "run.json").write_text(json.dumps({**info, "status": "running"}))
    history = (FIXTURE / "history.csv").read_text()
    (out / "history.csv").write_text(history[: len(history) // 2])  # cut inside a line
    app = create_app([out], refresh_ms=300, warm=False)
    server = make_server("127.0.0.1", _free_port(), app.server, threaded=True)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        with sync_playwright() as p:
            browser = _launch(p)
            page = browser.new_page()
            page.goto(f"http://127.0.0.1:{server.server_port}/")
            page.wait_for_selector("#history .js-plotly-plot .scatterlayer .trace")
            assert "running" in page.inner_text("#run-status")
            assert page.locator("#front .scatterlayer path.point").count() == 0
            shutil.copy(FIXTURE / "pareto.csv", out / "pareto.csv")
            (out / "history.csv").write_text(history)
            (out / "run.json").write_text(json.dumps(info))  # "complete" last, as the runner does
            page.wait_for_function("document.querySelector('#front .scatterlayer .trace') && document"
                                   ".querySelector('#front .scatterlayer .trace').querySelectorAll('path.point')"
                                   ".length === 158", timeout=30_000)
            assert "complete" in page.inner_text("#run-status")
            browser.close()
    finally:
        server.shutdown()


@pytest.mark.slow
def test_page_in_a_headless_browser(served, tmp_path):
    """Points = pareto.csv rows; a click opens the card with that design's J values and its path;
    the exported design evaluates to the same J through `mechatron evaluate --design`."""
    from playwright.sync_api import sync_playwright

    url, run = served
    _, rows = pareto_rows(run)
    with sync_playwright() as p:
        browser = _launch(p)
        page = browser.new_page(viewport={"width": 1500, "height": 1000}, accept_downloads=True)
        requests = []
        page.on("request", lambda r: requests.append(r.url))
        page.goto(url)
        page.wait_for_selector("#front .scatterlayer path.point")
        data = page.evaluate("""() => document.querySelector('#front .js-plotly-plot').data
                                   .filter(t => t.meta && t.meta.role === 'front').map(t => [Array.from(t.x), Array.from(t.y)])""")
        assert len(data) == 1
        assert sorted(zip(*data[0])) == sorted((float(r["J1"]), float(r["J2"])) for r in rows)
        points = page.locator("#front .scatterlayer .trace").first.locator("path.point")
        assert points.count() == len(rows)
        assert all(u.startswith(url) for u in requests), "everything is served locally"

        # click the point of the least J2 (the top-left of the plane is crowded elsewhere)
        k = int(np.argmin([float(r["J2"]) for r in rows]))
        box = page.evaluate("""(k) => { const t = document.querySelector('#front .scatterlayer .trace');
                                       const r = t.querySelectorAll('path.point')[k].getBoundingClientRect();
                                       return [r.x + r.width / 2, r.y + r.height / 2]; }""", k)
        page.mouse.move(*box)
        page.mouse.click(*box)
        card = page.wait_for_selector(".design-card .card-graph .js-plotly-plot", timeout=60_000)
        title = page.inner_text(".design-card b")
        row = int(title.split("(row ")[1].split(" ")[0])
        text = page.inner_text(".design-card .card-objectives")
        for name in ("J1", "J2"):
            assert f"{float(rows[row][name]):.6g}" in text
        assert page.locator(".design-card .card-objectives td").nth(2).inner_text() == \
            page.locator(".design-card .card-objectives td").nth(1).inner_text()  # simulated again = recorded
        names = page.evaluate("(el) => el._fullData.map(t => t.name)", card)
        assert "path" in names and "reference" in names and "u1" in names
        path = page.evaluate("(el) => Array.from(el._fullData.find(t => t.name === 'path').x).length", card)
        assert path == 2001  # 10 s at 5 ms

        page.click(".design-card .robust-button")
        page.wait_for_selector(".design-card .robust-summary", timeout=60_000)
        assert "20 initial states" in page.inner_text(".design-card .robust-out")

        with page.expect_download() as download:
            page.click(".design-card .export-button")
        design_file = tmp_path / "design.json"
        download.value.save_as(design_file)
        with page.expect_download() as png:
            page.click(".design-card .png-button")
        picture = tmp_path / "card.png"
        png.value.save_as(picture)
        assert picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        browser.close()

    out = tmp_path / "evaluated.json"
    done = subprocess.run([sys.executable, "-m", "mechatron.cli", "evaluate", "serial-parallel-3dof", "--design",
                           str(design_file), "--json", str(out)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    evaluated = json.loads(out.read_text())
    assert json.loads(design_file.read_text())["x"] == [float(rows[row][n]) for n in list(rows[row])[:64]]
    for name in ("J1", "J2"):
        assert evaluated[name] == pytest.approx(float(rows[row][name]), rel=1e-12)


def test_numerical_core_imports_no_web_framework():
    code = ("import sys, mechatron.problems, mechatron.experiments, mechatron.io, mechatron.simulation; "
            "import mechatron.explore.runs, mechatron.explore.cards; "
            "print(sorted(m for m in ('dash', 'plotly', 'flask', 'matplotlib') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
