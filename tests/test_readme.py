"""The README's promises: its Python example runs, and its quick start names the Makefile targets."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.realdata
def test_python_example_runs(shared_data, monkeypatch, capsys):
    example = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
    monkeypatch.chdir(README.parent)  # the example reads ../shared/data from the repository root
    exec(compile(example, "README.md", "exec"), {})
    assert re.match(r"\d+: ", capsys.readouterr().out)


def test_quick_start_is_two_make_targets_that_exist():
    text = README.read_text()
    quick = re.search(r"## Quick start.*?```bash\n(.*?)```", text, re.S).group(1)
    commands = [line.split("#")[0].strip() for line in quick.splitlines() if line.strip()]
    assert commands == ["make reproduce", "make test"]
    makefile = (README.parent / "Makefile").read_text()
    assert "\nreproduce: setup" in makefile and "\ntest: setup" in makefile
    assert "make test" in (README.parent / ".ci" / "run").read_text()
