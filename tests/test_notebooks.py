"""The notebooks run: their code cells are executed in order, from notebooks/ (no Jupyter needed).

A notebook whose metadata has ``"isph_jax": {"slow": true}`` (several minutes of simulation) runs with
``pytest -m slow``; the others run in CI.
"""

import json
import shutil
from pathlib import Path

import pytest

PATHS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def _slow(path: Path) -> bool:
    return bool(json.loads(path.read_text()).get("metadata", {}).get("isph_jax", {}).get("slow", False))


NOTEBOOKS = [pytest.param(p, id=p.name, marks=[pytest.mark.slow] if _slow(p) else []) for p in PATHS]


@pytest.mark.parametrize("path", NOTEBOOKS)
def test_notebook_runs(path, monkeypatch):
    cells = json.loads(path.read_text())["cells"]
    code = "\n\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    monkeypatch.chdir(path.parent)
    runs = path.parent / "runs"
    existed = runs.exists()
    try:
        exec(compile(code, str(path), "exec"), {"__name__": "__main__"})
    finally:
        if not existed:
            shutil.rmtree(runs, ignore_errors=True)
