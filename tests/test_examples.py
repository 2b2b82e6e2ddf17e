"""Execute the code cells of every notebook in ``examples/`` (no Jupyter kernel needed).

Cells run in order in one namespace with the Agg matplotlib backend, from the examples
folder; IPython magics and shell lines (``%``, ``!``) are skipped. Notebooks must be stored
without outputs.
"""
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parent.parent
# pytest (rootdir "prepend" import mode) puts tests/ on sys.path for this file; the project is
# an editable install resolved by a meta-path finder that runs *after* sys.path, so without the
# repository root on sys.path "import surrogate" would find tests/surrogate/ as a namespace
# package. With the root on sys.path the real (regular) packages win.
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

nbformat = pytest.importorskip("nbformat")

EXAMPLES = ROOT / "examples"
NOTEBOOKS = sorted(EXAMPLES.glob("*.ipynb"))


def _code(cell) -> str:
    lines = cell.source.splitlines()
    return "\n".join("" if line.lstrip().startswith(("%", "!")) else line for line in lines)


def test_surrogate_notebook_exists():
    assert (EXAMPLES / "surrogate.ipynb") in NOTEBOOKS


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path: Path, monkeypatch):
    import matplotlib.pyplot as plt

    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    monkeypatch.chdir(path.parent)
    namespace = {"__name__": "__main__", "display": lambda *a, **k: None}
    for i, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        assert not cell.get("outputs"), f"{path.name}: cell {i} has stored outputs; clear them"
        code = compile(_code(cell), f"{path.name}[cell {i}]", "exec")
        exec(code, namespace)  # noqa: S102 - executing our own example
    plt.close("all")
