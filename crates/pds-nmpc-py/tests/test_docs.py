"""The examples of docs/python.md run (with a non-interactive matplotlib if it is installed)."""

import re

import pytest

from conftest import ROOT

DOC = ROOT / "docs" / "python.md"


def blocks():
    if not DOC.exists():
        return []
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)


@pytest.mark.parametrize("index", range(3))
def test_docs_example_runs(index, monkeypatch, capsys):
    code = blocks()
    if not code:
        pytest.skip("docs/python.md not found (not run from a checkout)")
    assert len(code) == 3
    try:
        import matplotlib

        matplotlib.use("Agg")
    except ImportError:
        pass
    # A shorter comparison than the page's, same code path.
    source = code[index].replace("runs=10", "runs=2")
    exec(compile(source, f"docs/python.md block {index}", "exec"), {"__name__": "__docs__"})
    out = capsys.readouterr().out
    expected = [("step 4:", "PDS-SNMPC"), ("distance",), ("pds:", "det:")][index]
    assert all(e in out for e in expected), out
