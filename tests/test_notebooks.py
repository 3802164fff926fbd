"""The notebooks in notebooks/ run top to bottom (nbclient), so they cannot rot; each asserts what it shows.

They are stored executed, at full size, so a reader sees their printed figures and plots. A notebook
whose full size is too slow for the suite tags one code cell ``parameters``; the test runs it with
the assignments of :data:`CI_PARAMETERS` in a cell inserted after that one (what papermill does).
"""

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
# a 64 x 64 grid at m = 3 still runs one crack with one tip below c_s (the notebook asserts it)
CI_PARAMETERS = {"mode3_crack": "GRID = 64"}


def test_the_three_notebooks_are_there():
    assert {p.stem for p in NOTEBOOKS} == {"calibration", "mode3_crack", "horizon_sweep"}


def _parameter_cells(nb) -> list[int]:
    return [i for i, c in enumerate(nb.cells) if "parameters" in c.get("metadata", {}).get("tags", [])]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_stored_executed(path):
    """Every code cell ran, in order, without an error; each notebook shows at least one figure (a PNG output)."""
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1)), "run top to bottom once"
    outputs = [o for c in code for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs), "no figure stored"
    assert len(_parameter_cells(nb)) == (path.stem in CI_PARAMETERS)


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch, user_environ):
    env = user_environ(MPLBACKEND="Agg", PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    for name in ("PYTHONPATH", "MPLBACKEND", "XLA_FLAGS"):  # the kernel inherits them: XLA's default flags, as a user has
        if name in env:
            monkeypatch.setenv(name, env[name])
        else:
            monkeypatch.delenv(name, raising=False)
    nb = nbformat.read(path, as_version=4)
    if path.stem in CI_PARAMETERS:
        nb.cells.insert(_parameter_cells(nb)[0] + 1, nbformat.v4.new_code_cell(CI_PARAMETERS[path.stem]))
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
