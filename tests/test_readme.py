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
