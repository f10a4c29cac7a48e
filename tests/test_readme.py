"""The README's examples run as written (in a fresh folder: the training one writes runs/), and the README
stays a first-five-minutes page."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)


def test_readme_is_short_and_starts_with_the_two_commands():
    text = README.read_text()
    assert len(text.splitlines()) <= 150
    first = re.search(r"```\n(.*?)```", text, re.S).group(1)
    assert first.splitlines()[0].startswith("make run") and first.splitlines()[1].startswith("make test")


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_example_runs(index, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = compile(BLOCKS[index], f"README.md example {index + 1}", "exec")
    exec(code, {"__name__": "__readme__"})
    first = capsys.readouterr().out
    assert "nan" not in first.lower()
    if "train(" in BLOCKS[index]:
        # A user runs it again in the same folder: it reuses the finished run, and prints the same figures.
        exec(code, {"__name__": "__readme__"})
        assert capsys.readouterr().out == first
