"""Results files: round trip through peridax.io.load, XDMF, exact restart, damaged files, disk full."""

import dataclasses
import errno
import shutil
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

import peridax as pdx
from peridax import _scene, cli, io
from peridax._chunked import concatenate

# m = horizon / spacing = 1.2: an 8-bond stencil keeps compile times small
TINY = ("grid.shape=[20,20]", "material.horizon=0.06", "time.duration=0.6", "outputs.saves=4", "outputs.figures=false")


@pytest.fixture(scope="module")
def setup():
    return _scene.build(_scene.load("mode3_edge_crack", TINY))


def _write_run(setup, directory, *, stop_after=None, checkpoint=None):
    """The CLI's loop without the terminal: chunks -> writer. Returns the in-memory chunks it wrote."""
    if checkpoint is None:
        writer = io.ResultsWriter.create(directory, scene_text=setup.scene.text, name=setup.scene.name, info=cli.describe(setup), grid=cli._grid_record(setup), saves=setup.saves)
        u, v, start, work = setup.u0, setup.v0, 0, (0.0, 0.0)
    else:
        writer = io.ResultsWriter.reopen(directory)
        u, v, start, work = checkpoint.u, checkpoint.v, checkpoint.chunk, (checkpoint.load_work, checkpoint.collar_work)
    parts = []
    chunks = pdx.simulate_chunks(setup.model, u, v, dt=setup.dt, chunks=setup.saves, steps_per_chunk=setup.steps_per_save, start_chunk=start, work_so_far=work, boundary_displacement=setup.boundary_displacement)
    for c, part in enumerate(chunks, start=start):
        fields, diagnostics = cli._diagnose(setup, part)
        writer.append(part, fields=fields, diagnostics=diagnostics, checkpoint=cli._checkpoint(setup, part, c + 1))
        parts.append(part)
        if stop_after is not None and c + 1 == stop_after:
            break
    return parts


@pytest.fixture(scope="module")
def run(setup, tmp_path_factory):
    directory = tmp_path_factory.mktemp("run")
    return directory, concatenate(_write_run(setup, directory))


def _equal(a: pdx.Solution, b: pdx.Solution):
    for f in dataclasses.fields(pdx.Solution):
        x, y = np.asarray(getattr(a, f.name)), np.asarray(getattr(b, f.name))
        assert x.dtype == y.dtype and x.shape == y.shape, f.name
        np.testing.assert_array_equal(x, y, err_msg=f.name)


def test_round_trip_to_equality(run):
    directory, sol = run
    loaded = pdx.io.load(directory / io.RESULTS)
    assert isinstance(loaded, pdx.Solution)
    _equal(loaded, sol)
    np.testing.assert_array_equal(loaded.energy_residual, sol.energy_residual)


def test_chunked_run_is_simulate(setup, run):
    """The chunked run computes what one simulate call computes (to round-off: accelerations are re-derived per chunk)."""
    _, sol = run
    whole = pdx.simulate(setup.model, setup.u0, setup.v0, dt=setup.dt, steps=setup.steps, save_every=setup.steps_per_save, boundary_displacement=setup.boundary_displacement)
    for name in ("t", "u", "v", "kinetic", "potential", "collar_work"):
        np.testing.assert_allclose(getattr(sol, name), getattr(whole, name), rtol=1e-11, atol=1e-13, err_msg=name)


def test_file_holds_scene_versions_constants_coordinates(setup, run):
    directory, _ = run
    info = io.read_info(directory)
    assert _scene.parse(info.scene_text, "stored").data == setup.scene.data
    assert info.status == "running" and info.saves_completed == setup.saves + 1 == info.saves_planned + 1
    assert info.attrs["version_peridax"] == pdx.__version__ and "version_jax" in info.attrs
    assert info.material["shear_modulus"] == pytest.approx(float(setup.model.material.shear_modulus), rel=1e-15)
    np.testing.assert_allclose(info.grid["x"], (np.arange(20) + 0.5) * 0.05, rtol=1e-14)
    assert info.fields["damage"].shape == (setup.saves + 1, 20, 20) and info.diagnostics["crack_length"].shape == (setup.saves + 1,)
    with h5py.File(directory / io.RESULTS) as f:
        u = f["solution/u"]
        assert u.chunks == (1, 20, 20) and u.compression == "gzip" and u.maxshape[0] is None


def test_xdmf_names_existing_datasets_with_their_shapes(setup, run):
    directory, sol = run
    root = ET.parse(directory / io.XDMF).getroot()
    steps = root.findall("./Domain/Grid/Grid")
    assert [float(g.find("Time").get("Value")) for g in steps] == [float(t) for t in sol.t]
    with h5py.File(directory / io.RESULTS) as f:
        items = root.iter("DataItem")
        hdf = [d for d in items if d.get("Format") == "HDF"]
        assert len(hdf) == len(steps) * 4  # geometry + u, v, damage
        for d in hdf:
            file, path = d.text.strip().split(":")
            assert file == io.RESULTS and path in f, path
            assert tuple(int(n) for n in d.get("Dimensions").split()) == f[path].shape, path
        for i, g in enumerate(steps):
            assert g.find("Topology").get("Dimensions") == "20 20"
            for slab in g.findall("Attribute/DataItem"):
                start = [int(n) for n in slab.find("DataItem").text.split()]
                assert start == [i, 0, 0, 1, 1, 1, 1, 20, 20]


def test_resume_is_bit_for_bit(setup, run, tmp_path):
    _, sol = run
    _write_run(setup, tmp_path, stop_after=2)
    assert io.completed_saves(tmp_path) == 3
    _write_run(setup, tmp_path, checkpoint=io.read_checkpoint(tmp_path))
    _equal(pdx.io.load(tmp_path), sol)


def test_disk_full_stops_with_clear_error_and_keeps_chunks(setup, tmp_path, monkeypatch):
    calls = {"n": 0}
    real = shutil.copyfile

    def copyfile(src, dst):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(io.shutil, "copyfile", copyfile)
    with pytest.raises(io.ResultsError, match=r"results.h5: the disk is full\. The file keeps the 3 saves"):
        _write_run(setup, tmp_path)
    assert pdx.io.load(tmp_path).t.shape == (3,)
    assert not (tmp_path / (io.RESULTS + ".tmp")).exists()


def test_refuses_a_folder_holding_another_run(setup, run):
    directory, _ = run
    with pytest.raises(io.ResultsError, match="already holds a run .* --overwrite"):
        _write_run(setup, directory)


def test_unwritable_folder(setup, tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(io.ResultsError, match="cannot write to the output folder .*file/out"):
        _write_run(setup, tmp_path / "file" / "out")


@pytest.mark.parametrize("damage", ["garbage", "truncated", "foreign", "missing"])
def test_damaged_files_give_clear_errors(run, tmp_path, damage):
    directory, _ = run
    path = tmp_path / io.RESULTS
    if damage == "garbage":
        path.write_bytes(b"not an hdf5 file at all" * 100)
    elif damage == "truncated":
        data = (directory / io.RESULTS).read_bytes()
        path.write_bytes(data[: len(data) // 2])
    elif damage == "foreign":
        with h5py.File(path, "w") as f:
            f["x"] = np.zeros(3)
    with pytest.raises(io.ResultsError) as info:
        pdx.io.load(path)
    assert str(path) in str(info.value)
    assert {"garbage": "truncated or corrupted", "truncated": "truncated or corrupted", "foreign": "not a peridax results file", "missing": "no such results file"}[damage] in str(info.value)


def test_missing_dataset_is_a_clear_error(run, tmp_path):
    directory, _ = run
    path = tmp_path / io.RESULTS
    shutil.copyfile(directory / io.RESULTS, path)
    with h5py.File(path, "a") as f:
        del f["solution/v"]
    with pytest.raises(io.ResultsError, match=f"{path}: damaged results file: cannot read /solution"):
        pdx.io.load(path)
