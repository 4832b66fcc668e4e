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
from mechatron.explore import create_app, figures
from mechatron.explore.runs import RunView, mcdm_picks, parse_weights, read_csv_table
from mechatron.explore.views import card_views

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
    """The default views work for a user's own system; the 3-DOF and five-bar draw their links."""
    import mechatron.examples.one_link_arm  # noqa: F401 (registers "one-link-arm")
    from mechatron.problems import get_problem

    for name, links in (("one-link-arm", 0), ("five-bar", 1), ("serial-parallel-3dof", 1)):
        problem = get_problem(name)
        x = (problem.xl + problem.xu) / 2
        result = problem.simulate(x[None], record=True)
        views = card_views(problem, x, result)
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


# -- issue 17: the explorer survives every run -----------------------------------------------------
def _zdt1_run(out: Path, evaluations: int = 300) -> Path:
    config = RunConfig(problem="pymoo:zdt1", algorithm="moeed", evaluations=evaluations, seed=1,
                       checkpoint_seconds=None, algorithm_options={"pop_size": 20, "second_pop_size": 20})
    start_run(config, out)
    return out


def _callback(output: str, outputs, inputs: list, state: list | None = None, changed: list | None = None) -> str:
    """A Dash callback request body as the page sends it."""
    body = {"output": output, "outputs": outputs, "inputs": inputs, "changedPropIds": changed or []}
    if state is not None:
        body["state"] = state
    return json.dumps(body)


FOLLOW = "..versions.data...run-status.children.."
FOLLOW_OUT = [{"id": "versions", "property": "data"}, {"id": "run-status", "property": "children"}]
CARDS = "..cards.children...card-ids.data.."
CARDS_OUT = [{"id": "cards", "property": "children"}, {"id": "card-ids", "property": "data"}]
DRAW = "..front.figure...history.figure...control-message.children.."
DRAW_OUT = [{"id": "front", "property": "figure"}, {"id": "history", "property": "figure"},
            {"id": "control-message", "property": "children"}]


def _follow(token, n=1, versions=None) -> str:
    return _callback(FOLLOW, FOLLOW_OUT, [{"id": "tick", "property": "n_intervals", "value": n}],
                     [{"id": "versions", "property": "data", "value": versions},
                      {"id": "server", "property": "data", "value": token}], ["tick.n_intervals"])


def _click(customdata, ids=()) -> str:
    return _callback(CARDS, CARDS_OUT, [{"id": "front", "property": "clickData",
                                         "value": {"points": [{"customdata": customdata}]}}, [], []],
                     [{"id": "card-ids", "property": "data", "value": list(ids)}], ["front.clickData"])


def _draw(x, y, logs=("x", "y"), weights=None, names=("f1", "f2")) -> str:
    lows = [{"id": {"name": n, "type": "fmin"}, "property": "value", "value": None} for n in names]
    highs = [{"id": {"name": n, "type": "fmax"}, "property": "value", "value": None} for n in names]
    return _callback(DRAW, DRAW_OUT, [{"id": "versions", "property": "data", "value": [1]},
                                      {"id": "x-axis", "property": "value", "value": x},
                                      {"id": "y-axis", "property": "value", "value": y},
                                      {"id": "log-axes", "property": "value", "value": list(logs)},
                                      {"id": "weights", "property": "value", "value": weights}, lows, highs],
                     [[{"id": {"name": n, "type": "fmin"}, "property": "id", "value": {"name": n, "type": "fmin"}}
                       for n in names]], ["weights.value"])


def _post(client, body: str):
    return client.post("/_dash-update-component", data=body, content_type="application/json")


@pytest.fixture(scope="module")
def zdt1_run(tmp_path_factory) -> Path:
    return _zdt1_run(tmp_path_factory.mktemp("zdt1") / "zdt1")


def test_host_header_must_name_the_bound_address(zdt1_run):
    """DNS rebinding: a page of attacker.example resolving to 127.0.0.1 is refused (4xx, one line)."""
    from mechatron.explore.guard import allowed_hosts, host_allowed, split_host

    client = create_app([zdt1_run], warm=False, host="127.0.0.1", port=8050).server.test_client()
    for host in ("127.0.0.1:8050", "localhost:8050", "[::1]:8050", "LOCALHOST:8050"):
        assert client.get("/", headers={"Host": host}).status_code == 200, host
    for host in ("attacker.example", "attacker.example:8050", "localhost:8051", "127.0.0.1", "127.0.0.1:8050@x",
                 "", "localhost:99999", "[::1"):
        response = client.get("/_dash-layout", headers={"Host": host})
        assert response.status_code == 400 and b"Host header" in response.data, host
        assert response.data.count(b"\n") == 1 and b"attacker" not in response.data, host
    # bound elsewhere: that address (and --allow-host names), not loopback names
    names = allowed_hosts("192.168.1.5", ["tunnel.example", "localhost:9000"])
    assert host_allowed("192.168.1.5:8050", names, 8050) and host_allowed("tunnel.example:8050", names, 8050)
    assert host_allowed("localhost:9000", names, 8050) and not host_allowed("localhost:9001", names, 8050)
    with pytest.raises(ValueError, match="--allow-host"):
        allowed_hosts("127.0.0.1", ["a b"])
    result = CliRunner().invoke(cli_app, ["explore", str(zdt1_run), "--allow-host", "a/b"])
    assert result.exit_code == 2 and "--allow-host: give a host name" in result.output
    assert not host_allowed("localhost:8050", names, 8050) and not host_allowed("attacker.example:8050", names, 8050)
    assert {"localhost", "0.0.0.0"} <= allowed_hosts("0.0.0.0") and host_allowed("localhost", allowed_hosts("::1"), 80)
    assert split_host("[::1]:8050") == ("[::1]", 8050) and split_host("a b") is None
    # port None (a server on a free port chosen later): the name is checked, any port passes
    assert create_app([zdt1_run], warm=False).server.test_client().get(
        "/", headers={"Host": "attacker.example:5000"}).status_code == 400


def test_request_bodies_are_limited(zdt1_run):
    client = create_app([zdt1_run], warm=False).server.test_client()
    response = _post(client, json.dumps({"output": "x" * (2 << 20)}))
    assert response.status_code == 413 and len(response.data) < 200 and b"xxxx" not in response.data


def test_malformed_callback_bodies_get_a_clear_4xx(zdt1_run):
    """Each refused with one line naming what is wrong, never a 500, never the body's own text."""
    app = create_app([zdt1_run], warm=False)
    client = app.server.test_client()
    token = app.explorer.token
    assert _post(client, _follow(token)).status_code == 200  # the page's own request goes through
    marker = "ECHO" * 10
    earlier = create_app([zdt1_run], warm=False).explorer  # the same server before a restart
    stale = earlier.open_card(0, 0)
    robust_stale = _callback('{"card":["MATCH"],"type":"robust-out"}.children',
                             {"id": {"card": stale, "type": "robust-out"}, "property": "children"},
                             [{"id": {"card": stale, "type": "robust"}, "property": "n_clicks", "value": 1}],
                             None, [json.dumps({"card": stale, "type": "robust"}, separators=(",", ":")) + ".n_clicks"])
    bodies = {
        "not JSON": "{" + marker, "a list": json.dumps([marker]), "nested too deep": "[" * 100_000 + "]" * 100_000,
        "unknown output": _callback(marker, {}, []),
        "wrong number of inputs": _callback(FOLLOW, FOLLOW_OUT, []),
        "wrong id": _callback(FOLLOW, FOLLOW_OUT, [{"id": marker, "property": "n_intervals", "value": 1}]),
        "wrong type": _follow(token, n=marker),
        "huge string": _draw("f1", "f2", weights=marker * 20_000),
        "unknown axis": _draw(marker, "f2"),
        "bad click": _click([marker, 0]),
        "click on no run": _click([7, 0, 1.0, 1.0]),
        "stale card ids": _click([0, 0], ids=[stale]),
        "stale card": robust_stale,
        "a card id of another kind": robust_stale.replace(f'"{stale}"', "[1]"),
    }
    for what, body in bodies.items():
        response = _post(client, body)
        text = response.get_data(as_text=True)
        if what == "click on no run":  # a well-formed click that names nothing: said in the page
            assert response.status_code == 200 and "cannot open a card: no run 7" in text
            continue
        assert 400 <= response.status_code < 500, (what, response.status_code, text[:300])
        assert response.mimetype == "text/plain" and text.count("\n") == 1, what
        assert marker not in text and "Traceback" not in text, what
    assert "409" in _post(client, robust_stale).get_data(as_text=True)
    assert "reload the page" in _post(client, robust_stale).get_data(as_text=True)
    # a tab from an earlier start of the server is told so in its page
    assert "restarted since this page was loaded" in _post(client, _follow(earlier.token)).get_data(as_text=True)


def test_cards_are_kept_in_a_bounded_cache(zdt1_run):
    """A flood of card requests holds the server to max_cards cards (least recently used dropped)."""
    from mechatron.explore.app import MAX_CACHED_CARDS
    from mechatron.explore.guard import StaleCard

    app = create_app([zdt1_run], warm=False, max_cards=5)
    explorer = app.explorer
    ids = [explorer.open_card(0, k % len(explorer.runs[0].F)) for k in range(40)]
    assert list(explorer.cards) == ids[-5:]
    assert explorer.card(ids[-5]) is not None  # used again: now the most recent
    explorer.open_card(0, 0)
    assert ids[-5] in explorer.cards and ids[-4] not in explorer.cards and len(explorer.cards) == 5
    assert explorer.card(ids[0]) is None and "dropped from the server's memory" in json.dumps(
        explorer.card_layout(ids[0]).to_plotly_json(), default=str)
    with pytest.raises(StaleCard):
        explorer.card("0bad-1")
    # the page: clicks far beyond the limit leave the default cache at its size
    app = create_app([zdt1_run], warm=False)
    client = app.server.test_client()
    F = app.explorer.runs[0].F
    for n in range(MAX_CACHED_CARDS + 10):
        k = n % len(F)
        assert _post(client, _click([0, k, *F[k].tolist()])).status_code == 200
    assert len(app.explorer.cards) == MAX_CACHED_CARDS


def _empty_run(tmp_path) -> Path:
    """`mechatron optimize --evaluations 300 --seed 1`: serial-parallel-3dof, complete, no feasible design."""
    out = tmp_path / "empty"
    done = subprocess.run([sys.executable, "-m", "mechatron.cli", "optimize", "--evaluations", "300", "--seed", "1",
                           "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="module")
def empty_run(tmp_path_factory) -> Path:
    return _empty_run(tmp_path_factory.mktemp("empty"))


def test_an_empty_front_says_no_feasible_design_yet(empty_run, tmp_path):
    """No crash (it was `cannot reshape array of size 0`); the page says so and picks the front up."""
    out = tmp_path / "run"
    shutil.copytree(empty_run, out)
    view = RunView(out)
    assert view.status == "complete" and view.F.shape == (0, 2) and view.X.shape == (0, 64)
    assert "no feasible design yet" in view.message and "300 evaluations" in view.message
    app = create_app([out], warm=False)
    client = app.server.test_client()
    layout = client.get("/_dash-layout").get_data(as_text=True)
    assert "no feasible design yet" in layout and "0 designs" in layout
    assert _post(client, _draw("J1", "J2", names=("J1", "J2"))).status_code == 200
    # the front comes (here: the fixture run's files, same problem): the page's next tick shows it
    versions = [run.version for run in app.explorer.runs]
    for name in ("pareto.csv", "history.csv", "run.json"):
        shutil.copy(FIXTURE / name, out / name)
    response = _post(client, _follow(app.explorer.token, versions=versions))
    assert response.status_code == 200
    status = response.get_data(as_text=True)
    assert "158 designs" in status and "no feasible design yet" not in status
    assert len(app.explorer.runs[0].F) == 158


def test_a_live_run_before_its_first_feasible_design(tmp_path):
    """Every checkpoint of a run whose archive is still empty reads as "no feasible design yet"."""
    out = tmp_path / "live"
    seen = []

    def progress(row):
        view.refresh()
        seen.append((view.status, len(view.F), view.message))

    view = RunView(out)
    config = RunConfig(problem="serial-parallel-3dof", algorithm="moeed", evaluations=300, seed=1,
                       checkpoint_generations=1, checkpoint_seconds=None)
    start_run(config, out, progress=progress)
    live = [s for s in seen if s[0] == "running"]
    assert live and all(n == 0 and "no feasible design yet" in message for _, n, message in live)


def test_a_robust_runs_card_shows_its_scenarios(tmp_path):
    """The card of a robust run (it failed: 'NoneType' object is not subscriptable): the robust
    objectives simulated again, a row per scenario as `evaluate --robust` gives them, the nominal views."""
    import mechatron.examples.one_link_arm  # noqa: F401 (registers "one-link-arm")
    from mechatron.problems import get_problem
    from mechatron.robust import parse_scenarios

    scenarios = parse_scenarios(get_problem("one-link-arm"), "initial-state:3:0.1")
    config = RunConfig(problem="one-link-arm", algorithm="moeed", evaluations=200, seed=1, checkpoint_seconds=None,
                       algorithm_options={"pop_size": 20, "second_pop_size": 20},
                       robust={"scenarios": scenarios.to_dict(), "statistic": "mean", "max_failure_share": 0.0})
    start_run(config, tmp_path / "robust")
    app = create_app([tmp_path / "robust"], warm=False)
    run = app.explorer.runs[0]
    assert len(run.F) > 0, run.message
    card = app.explorer.cards[app.explorer.open_card(0, 0)]
    assert card["error"] == "", card["error"]
    assert [sim for *_, sim in card["objectives"]] == pytest.approx(run.F[0].tolist(), rel=1e-12)
    problem = run.problem()
    result = problem.simulate(run.X[:1])
    table = card["views"][0]
    assert table["kind"] == "table" and table["columns"] == ["scenario", "ISE", "effort", "status", "failure"]
    assert table["rows"] == [[r["label"], *r["objectives"], r["status"], r["failure"] or "-"]
                             for r in problem.scenario_rows(result)]
    assert len(table["rows"]) == 3 and "mean over 3 scenarios" in card["note"]
    assert [v["title"] for v in card["views"][1:]] == ["y1 over time (nominal)", "inputs against their limits "
                                                       "(nominal)", "design variables (nominal)"]
    assert card["summary"]["failure_share"] == 0.0
    layout = json.dumps(app.explorer.card_layout(next(reversed(app.explorer.cards))).to_plotly_json(), default=str)
    assert "x0 box 2" in layout
    from mechatron.explore.cards import robustness

    assert len(robustness(problem, run.X[0])["cases"]) == 20  # Table 5's check: on the nominal problem


@pytest.fixture(scope="module")
def negative_run(tmp_path_factory) -> Path:
    """A hybrid run on pymoo's g1 (single objective, best J = -15)."""
    out = tmp_path_factory.mktemp("g1") / "g1"
    start_run(RunConfig(problem="pymoo:g1", algorithm="hybrid", evaluations=400, seed=1, checkpoint_seconds=None,
                        algorithm_options={"pop_size": 20}), out)
    return out


def test_objectives_that_are_not_positive_are_drawn(negative_run):
    """J < 0: a linear y axis (the page says why), the best J over generations, a card of best.json."""
    app = create_app([negative_run], warm=False)
    client = app.server.test_client()
    run = app.explorer.runs[0]
    assert run.F.shape == (1, 1) and run.F[0, 0] < 0 and run.best["status"] == "feasible"
    layout = client.get("/_dash-layout").get_json()
    text = json.dumps(layout)
    assert "f1 is shown on a linear axis: a log axis needs positive values" in text
    assert "card of the best design (best.json)" in text
    drawn = _post(client, _draw("front member", "f1", names=("f1",))).get_json()["response"]
    front = drawn["front"]["figure"]
    assert front["layout"]["yaxis"]["type"] == "linear" and front["data"][0]["y"] == run.F[:, 0].tolist()
    assert "linear axis" in drawn["control-message"]["children"]
    # the history: best J per generation, its last the best design's J
    history = figures.history_figure(app.explorer.runs)
    best = next(t for t in history["data"] if t["yaxis"] == "y")
    assert history["layout"]["yaxis"]["title"]["text"] == "best J"
    assert len(best["x"]) == len(run.history["generation"]) > 10 and best["y"][-1] == pytest.approx(run.F[0, 0])
    # the best design's card, from best.json
    body = _callback(CARDS, CARDS_OUT, [{"id": "front", "property": "clickData", "value": None}, [],
                                        [{"id": {"run": 0, "type": "best"}, "property": "n_clicks", "value": 1}]],
                     [{"id": "card-ids", "property": "data", "value": []}], ['{"run":0,"type":"best"}.n_clicks'])
    response = _post(client, body)
    assert response.status_code == 200, response.get_data(as_text=True)
    card = next(iter(app.explorer.cards.values()))
    assert card["x"].tolist() == run.best["x"] and "best design (best.json: feasible)" in response.get_data(as_text=True)
    # positive values keep their log axes
    from mechatron.explore.figures import log_axes

    assert log_axes(app.explorer.runs, "front member", "f1", True, True, {})[:2] == (False, False)
    assert log_axes([RunView(FIXTURE)], "J1", "J2", True, True, {}) == (True, True, "")


def test_a_truncated_pareto_csv_is_said(fixture_run, monkeypatch):
    """153 of 402 designs was shown as complete: the page and the command line say they disagree."""
    text = (fixture_run / "pareto.csv").read_text()
    lines = text.splitlines(keepends=True)
    (fixture_run / "pareto.csv").write_text("".join(lines[:101]) + lines[101][:40])  # cut inside a line
    view = RunView(fixture_run)
    assert len(view.F) == 100
    assert "pareto.csv and the run disagree: the file holds 100 designs (1 line(s) unreadable), run.json " \
           "records 158" in view.message
    layout = create_app([fixture_run], warm=False).server.test_client().get("/_dash-layout").get_data(as_text=True)
    assert "the run disagree" in layout
    import dash

    monkeypatch.setattr(dash.Dash, "run", lambda self, **kwargs: None)  # start, do not serve
    result = CliRunner().invoke(cli_app, ["explore", str(fixture_run)])
    assert result.exit_code == 0 and "disagree" in result.output and "records 158" in result.output
    (fixture_run / "pareto.csv").write_text(text + "1," * 100 + "x" * 200_000 + "\n")  # csv's field limit
    assert "pareto.csv is unreadable (field larger than field limit" in RunView(fixture_run).message
    (fixture_run / "pareto.csv").write_text(text)  # whole again: nothing said
    assert RunView(fixture_run).message == ""


@pytest.mark.slow
def test_page_says_no_feasible_design_yet_in_a_browser(empty_run, tmp_path):
    """`optimize --evaluations 300 --seed 1` then `explore`: the page says so, keeps serving, and
    draws the front once the run's files hold one."""
    if not Path(CHROMIUM).exists():
        pytest.skip(f"chromium is not at {CHROMIUM}")
    from playwright.sync_api import sync_playwright
    from werkzeug.serving import make_server

    out = tmp_path / "run"
    shutil.copytree(empty_run, out)
    app = create_app([out], refresh_ms=300, warm=False, host="127.0.0.1")
    server = make_server("127.0.0.1", _free_port(), app.server, threaded=True)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True)
            page = browser.new_page()
            page.goto(f"http://127.0.0.1:{server.server_port}/")
            page.wait_for_selector("#front .js-plotly-plot")
            assert "no feasible design yet" in page.inner_text("#run-status")
            page.wait_for_function("document.querySelector('#front').innerText.includes('no feasible design yet')")
            for name in ("pareto.csv", "history.csv", "run.json"):
                shutil.copy(FIXTURE / name, out / name)
            page.wait_for_function("document.querySelector('#front .scatterlayer .trace') && document"
                                   ".querySelector('#front .scatterlayer .trace').querySelectorAll('path.point')"
                                   ".length === 158", timeout=30_000)
            assert "no feasible design yet" not in page.inner_text("#run-status")
            browser.close()
    finally:
        server.shutdown()


# -- what a newcomer tripped over, second trial (issue 23) ---------------------------------------
def test_explore_demo_does_not_warn_about_its_own_new_run(tmp_path, monkeypatch):
    """`explore --demo` starts the demo in a new directory: no warning that the directory is empty."""
    import time

    import dash

    import mechatron.experiments as experiments

    def slow_start(config, out, **kwargs):  # the real run writes run.json after building its problem
        time.sleep(0.5)
        info = json.loads((FIXTURE / "run.json").read_text())
        info["status"], info["summary"] = "running", None
        (Path(out) / "run.json").write_text(json.dumps(info))

    monkeypatch.setattr(experiments, "start_run", slow_start)
    monkeypatch.setattr(dash.Dash, "run", lambda self, **kwargs: None)  # start, do not serve
    out = tmp_path / "demo"
    result = CliRunner().invoke(cli_app, ["explore", "--demo", "--demo-out", str(out)])
    assert result.exit_code == 0, result.output
    assert "demo run started" in result.output
    assert 'how long: README, "How long things take"' in result.output  # one place for time estimates
    assert "warning" not in result.output and "is empty" not in result.output, result.output


def test_picks_are_computed_in_the_plane_as_drawn(fixture_run):
    """On log axes the knee and pseudo-weights picks are those of the log10 objectives normalised
    (the linear ones differ on this front), and the page says how they are computed."""
    from mechatron.explore.app import Explorer
    from mechatron.explore.runs import PICKS_SPACE

    explorer = Explorer([fixture_run])
    F = explorer.runs[0].F

    def marked(logs):
        front, _ = explorer.front("J1", "J2", logs, None, {})
        return {trace["meta"]["role"]: sorted(c[1] for c in trace["customdata"]) for trace in front["data"]
                if trace["meta"]["role"] != "front"}

    in_log, linear = mcdm_picks(np.log10(F)), mcdm_picks(F)
    assert in_log["knee"] != linear["knee"] and in_log["pseudo-weights 0.5, 0.5"] != linear["pseudo-weights 0.5, 0.5"]
    assert marked(["x", "y"]) == in_log
    assert marked([]) == linear
    assert mcdm_picks(F, log=(True, True)) == in_log and mcdm_picks(-F, log=(True, True)) == mcdm_picks(-F)
    layout = create_app([fixture_run], warm=False).server.test_client().get("/_dash-layout").get_data(as_text=True)
    assert PICKS_SPACE.split(":")[0] in json.loads(layout).__repr__()


def test_page_says_why_a_plane_is_empty_or_a_run_is_missing(fixture_run, tmp_path):
    """A filter with min > max, and a one-objective run beside a two-objective one, are said;
    the axes carry the objectives' meaning and units; "1 design", not "1 designs"."""
    from mechatron.explore.app import Explorer

    single = tmp_path / "single"
    single.mkdir()
    info = json.loads((FIXTURE / "run.json").read_text())
    header, rows = pareto_rows(fixture_run)
    explorer = Explorer([fixture_run])
    front, message = explorer.front("J1", "J2", ["x", "y"], None, {"J1": (0.03, 0.01)})
    assert "filter J1: min 0.03 > max 0.01, so no design passes; swap them" in message
    assert front["layout"]["xaxis"]["title"]["text"] == "J1, mean squared tracking error (m² + rad²)"
    assert front["layout"]["yaxis"]["title"]["text"] == "J2, mean squared torque (N² m²)"
    with open(single / "pareto.csv", "w", newline="") as handle:  # one design, one objective J
        writer = csv.writer(handle)
        writer.writerow(info["variable_names"] + ["J"])
        writer.writerow([rows[0][n] for n in info["variable_names"]] + ["0.5"])
    info["objective_names"], info["objective_labels"] = ["J"], ["J"]
    info["summary"]["archive_size"] = 1
    (single / "run.json").write_text(json.dumps(info))
    both = Explorer([fixture_run, single])
    _, message = both.front("J1", "J2", ["x", "y"], None, {})
    assert "single is not drawn in this plane: it has no J1 or J2 (its objectives: J; choose x = front member)" \
        in message
    layout = create_app([single], warm=False).server.test_client().get("/_dash-layout").get_data(as_text=True)
    assert "1 design from" in layout and "1 designs" not in layout


def test_failed_robustness_cases_read_failed():
    from mechatron.explore.app import _robust_layout

    result = {"objective_names": ["J1", "J2"], "statuses": {"failed": 1, "feasible": 1}, "completed": 1,
              "mean": [0.1, 0.2], "median": [0.1, 0.2], "std": None,
              "cases": [{"factor": -0.1, "status": "failed", "objectives": [1e300, 1e300]},
                        {"factor": 0.1, "status": "feasible", "objectives": [0.1, 0.2]}]}
    text = json.dumps(_robust_layout(result).to_plotly_json(), default=lambda o: o.to_plotly_json())
    assert "1e+300" not in text and text.count('"failed"') >= 3


def test_a_background_explore_stops_on_sigint(tmp_path):
    """`mechatron explore RUN &` (SIGINT ignored, as a shell does for background jobs) stops on kill -INT."""
    import os
    import signal
    import time

    port = _free_port()
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    proc = subprocess.Popen([sys.executable, "-m", "mechatron.cli", "explore", str(FIXTURE), "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        line = ""
        while "Ctrl-C stops" not in line:
            line = proc.stdout.readline()
            assert line or proc.poll() is None, "explore ended before serving"
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) is not None
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _card_views():
    t = np.linspace(0.0, 10.0, 201)
    small = 0.05 * np.sin(t)  # torques far below their 10 N m limits

    def lines(title, xlabel, ylabel, hlines=()):
        return {"kind": "lines", "title": title, "xlabel": xlabel, "ylabel": ylabel, "equal": False,
                "hlines": list(hlines), "series": [{"name": "a", "x": t.tolist(), "y": small.tolist(),
                                                    "dash": False, "fill": False}]}

    return [lines("path against the reference", "X (m)", "Z (m)"), lines("phi (rad) over time", "time (s)", "phi"),
            lines("inputs against their limits", "time (s)", "input (N m)",
                  [{"y": 10.0, "name": "+10 limit"}, {"y": -10.0, "name": "-10 limit"}]),
            lines("link outlines", "x in the link frame (m)", "links (m)")]


def test_card_torques_are_scaled_to_the_data_and_the_limits_said():
    fig = figures.card_figure(_card_views(), "a card")
    low, high = fig["layout"]["yaxis3"]["range"]
    assert -0.06 < low < -0.05 and 0.05 < high < 0.06  # not the +-10 N m limits
    titles = [a["text"] for a in fig["layout"]["annotations"]]
    assert "inputs against their limits · dotted: +10 limit, -10 limit (all beyond the axis)" in titles
    assert "range" not in fig["layout"]["yaxis"]  # views without limits keep plotly's autorange


@pytest.mark.slow
def test_card_axis_titles_do_not_overlap_panel_titles(tmp_path):
    """In a real browser, no x-axis title of the card's upper row overlaps a panel title of the row below,
    drawn as "Download card PNG" draws a card as wide as the page: 1000 px wide, its height scaled
    by the same factor (720 px of a 1480 px wide card: 486 px)."""
    from playwright.sync_api import sync_playwright

    import plotly

    script = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    fig = figures.card_figure(_card_views(), "a card")
    fig["layout"]["height"] = round(fig["layout"]["height"] * 1000 / 1480)
    page_file = tmp_path / "card.html"
    page_file.write_text(f"<html><body><div id='card' style='width:1000px'></div><script>{script.read_text()}"
                         f"</script><script>Plotly.newPlot('card', {json.dumps(fig['data'])}, "
                         f"{json.dumps(fig['layout'])});</script></body></html>")
    with sync_playwright() as p:
        browser = _launch(p)
        page = browser.new_page(viewport={"width": 1100, "height": 1000})
        page.goto(page_file.as_uri())
        page.wait_for_selector("#card .main-svg")
        boxes = page.evaluate("""() => {
            const box = el => { const r = el.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; };
            return {x: Array.from(document.querySelectorAll('#card .g-xtitle, #card [class^="g-x"][class$="title"]'))
                              .map(box).filter(b => b[2] > b[0]),
                    panels: Array.from(document.querySelectorAll('#card .annotation')).map(box)}; }""")
        browser.close()
    assert len(boxes["x"]) == 4 and len(boxes["panels"]) == 4, boxes

    def overlap(a, b):
        return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]

    assert not any(overlap(a, b) for a in boxes["x"] for b in boxes["panels"]), boxes


def test_cards_simulate_on_the_settings_the_run_recorded(tmp_path):
    """A card re-simulates a design on the problem the run ran (as a resume would): the kernel run.json
    names; a run recorded on a retired kernel (before the kernel option: v1) on the current one (v3),
    with a note saying so."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(FIXTURE, run)
    info = json.loads((run / "run.json").read_text())
    info["problem"]["kernel"] = "v3"
    (run / "run.json").write_text(json.dumps(info))
    assert RunView(run).problem().kernel == "v3" and RunView(run).kernel_note() == ""
    del info["problem"]["kernel"]  # recorded before the option: kernel v1, retired in 0.2.0
    (run / "run.json").write_text(json.dumps(info))
    view = RunView(run)
    assert view.problem().kernel == "v3"
    assert view.kernel_note().startswith("recorded on kernel v1 of serial-parallel-3dof, retired in mechatron "
                                         "0.2.0: simulated here on kernel v3")
    from mechatron.experiments import design_from_pareto  # export: the exact design, and the same note

    assert design_from_pareto(run, 0)["note"].endswith("; " + view.kernel_note())
