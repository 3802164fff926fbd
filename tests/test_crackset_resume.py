"""`peridax resume` of a results file written before the `crack` group existed: the group is rebuilt for the saved saves."""

import h5py
import jax
import numpy as np
import pytest

from peridax import cli, io
from peridax import scene as _scene
from peridax.integrate import _simulate

# the default scene (notch, irreversible bonds) shrunk: m = 1.2, an 8-bond stencil, 4 saves
TINY = ["grid.shape=[20,20]", "material.horizon=0.06", "time.duration=0.6", "outputs.saves=4", "outputs.figures=false"]


def _run(out, *extra):
    args = ["run", "--out", str(out)]
    for item in TINY:
        args += ["--set", item]
    return cli.main(args + list(extra))


def _compiled() -> tuple[int, int, int]:
    """Programs compiled so far: the chunk run, the collar at a save, the initial displacement."""
    backend = jax.default_backend()  # equinox's filter_jit wraps one jax.jit
    run, collar = (f.for_backend(backend)._cached._cache_size() for f in (_simulate._solve_jit, _scene._evaluate))
    return run, collar, _scene._initial_displacement._cache_size()


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """The uninterrupted run; its 4 chunks (one length) are one compiled program, at most one new of each kind."""
    out, before = tmp_path_factory.mktemp("whole"), _compiled()
    assert _run(out) == 0
    assert all(0 <= b - a <= 1 for a, b in zip(before, _compiled()))  # 0: the same program compiled earlier in this process
    return io.read_crack(out / io.RESULTS)


def _interrupted(out, monkeypatch):
    """A run stopped (Ctrl-C) after 2 of its 4 chunks: 3 saves committed."""
    real, calls = io.ResultsWriter.append, []

    def append(self, *args, **kwargs):
        real(self, *args, **kwargs)
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(io.ResultsWriter, "append", append)
        assert _run(out) == 130
    assert io.completed_saves(out) == 3


def _resumed(out, capsys) -> tuple[dict, str]:
    capsys.readouterr()
    assert cli.main(["resume", str(out)]) == 0
    assert io.read_info(out / io.RESULTS).status == "complete"
    return io.read_crack(out / io.RESULTS), capsys.readouterr().out


def test_resume_writes_the_missing_crack_group(whole, tmp_path, monkeypatch, capsys):
    _interrupted(tmp_path, monkeypatch)
    with h5py.File(tmp_path / io.RESULTS, "r+") as f:  # what a peridax without the crack group left
        del f["crack"]
    assert io.read_crack(tmp_path / io.RESULTS) == {}
    resumed, out = _resumed(tmp_path, capsys)
    assert "no crack group (an older peridax wrote it); written for the 3 saved saves" in out
    assert resumed.keys() == whole.keys() and resumed["units"] == whole["units"]
    for name in set(whole) - {"units"}:  # the rebuilt rows and the resumed ones are those of the uninterrupted run
        np.testing.assert_array_equal(resumed[name], whole[name], err_msg=name)


def test_resume_of_a_file_with_its_crack_group_adds_nothing(whole, tmp_path, monkeypatch, capsys):
    """The resumed rows are the uninterrupted run's; the same scene built again (the interrupted run, its resume) compiles nothing."""
    before = _compiled()
    _interrupted(tmp_path, monkeypatch)
    resumed, out = _resumed(tmp_path, capsys)
    assert _compiled() == before  # an equal scene's collar and initial field are equal static arguments: the programs are shared
    assert "no crack group" not in out
    for name in set(whole) - {"units"}:
        np.testing.assert_array_equal(resumed[name], whole[name], err_msg=name)
