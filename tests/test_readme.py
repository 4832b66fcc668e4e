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
