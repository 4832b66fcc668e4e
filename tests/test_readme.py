"""Every ```python block of README.md runs as written (and prints something)."""

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


def test_readme_has_python_snippets():
    assert BLOCKS


def test_readme_python_snippets_run_and_show_something():
    for k, block in enumerate(BLOCKS):
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            exec(compile(block, f"README.md python block {k + 1}", "exec"), {"__name__": "__readme__"})
        assert printed.getvalue().strip(), f"README python block {k + 1} shows nothing"


def test_time_estimates_point_to_one_place():
    """The README, `demo --help` and `explore --demo` give no disagreeing estimates: one section
    holds the measured figures (with the host), the others point to it (issue 23)."""
    from typer.testing import CliRunner

    from mechatron.cli import app

    text = README.read_text(encoding="utf-8")
    assert text.count("### How long things take") == 1 and text.count("(#how-long-things-take)") >= 2
    section = text.split("### How long things take")[1].split("\n#")[0]
    assert "load average" in section and "AMD EPYC" in section
    for stale in ("about a minute", "10-25 s", "1 to 2 minutes"):
        assert stale not in text
    demo = " ".join(CliRunner().invoke(app, ["demo", "--help"], terminal_width=200,
                                       env={"COLUMNS": "200"}).output.split())
    assert 'README, "How long things take"' in demo and "1 min 12 s" not in demo


def test_readme_paper2_command_can_decide_table2_and_says_how_long():
    """Issue 21, point 5: Table 2's claims need at least 2 seeds; the README's command runs enough
    of them and says what it costs."""
    text = README.read_text(encoding="utf-8")
    line = next(l for l in text.splitlines() if l.startswith("mechatron reproduce paper2"))
    runs = re.search(r"--table2-runs (\d+)", line) or re.search(r"--runs (\d+)", line)
    assert int(runs.group(1)) >= 2, line
    after = text[text.index(line):].split("\n", 6)
    assert any(re.search(r"about \d+ (min|h)", l) for l in after[1:5]), after


def test_reproduce_scale_help_describes_each_paper():
    """``--scale`` says what 1 means for paper1 and for paper2; ``--table2-scale`` what 1 means."""
    import typer

    from mechatron.cli import app

    params = {p.name: p.help for p in typer.main.get_command(app).commands["reproduce"].params}
    assert "paper1:" in params["scale"] and "960,000" in params["scale"]
    assert "paper2:" in params["scale"] and "stage 1" in params["scale"]
    assert "7200" in params["table2_scale"] and "NP 100" in params["table2_scale"]
