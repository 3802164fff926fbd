"""Results files: round trip through peridax.io.load, XDMF, exact restart, damaged files, disk full, locks, commits."""

import dataclasses
import errno
import os
import shutil
import signal
import socket
import subprocess
import sys
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

import peridax as pdx
from peridax import io
from peridax import scene as _scene
from peridax.cli import _execute
from peridax.integrate._chunks import concatenate
from peridax.io import _lock, _store, _xdmf

# m = horizon / spacing = 1.2: an 8-bond stencil keeps compile times small
TINY = ("grid.shape=[20,20]", "material.horizon=0.06", "time.duration=0.6", "outputs.saves=4", "outputs.figures=false")


@pytest.fixture(scope="module")
def setup():
    return _scene.build(_scene.load("mode3_edge_crack", TINY))


def _write_run(setup, directory, *, stop_after=None, checkpoint=None):
    """The CLI's loop without the terminal: chunks -> writer. Returns the in-memory chunks it wrote."""
    if checkpoint is None:
        writer = _execute.create_writer(setup, directory)
        u, v, start, work = setup.u0, setup.v0, 0, (0.0, 0.0)
    else:
        writer = io.ResultsWriter.reopen(directory)
        u, v, start, work = checkpoint.u, checkpoint.v, checkpoint.chunk, (checkpoint.load_work, checkpoint.collar_work)
    parts = []
    cracks = _execute.CrackTrack(setup, None if checkpoint is None else io.load(directory))
    chunks = pdx.integrate.simulate_chunks(
        setup.model,
        u,
        v,
        dt=setup.dt,
        chunks=setup.saves,
        steps_per_chunk=setup.steps_per_save,
        start_chunk=start,
        work_so_far=work,
        boundary_displacement=setup.boundary_displacement,
        irreversible=setup.irreversible,  # as peridax run: the scene's bonds stay broken, the file holds their history
        history0=None if checkpoint is None else checkpoint.history,
    )
    for c, part in enumerate(chunks, start=start):
        fields, diagnostics = _execute._diagnose(setup, part)
        try:
            checkpoint_c = io.Checkpoint.after_chunk(part, c + 1, setup.steps_per_save, setup.key)
            writer.append(part, fields=fields, diagnostics=diagnostics, checkpoint=checkpoint_c, crack=cracks.rows(part))
        except BaseException:
            writer.close()
            raise
        parts.append(part)
        if stop_after is not None and c + 1 == stop_after:
            break
    writer.close()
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
    whole = pdx.simulate(
        setup.model,
        setup.u0,
        setup.v0,
        dt=setup.dt,
        steps=setup.steps,
        save_every=setup.steps_per_save,
        boundary_displacement=setup.boundary_displacement,
    )
    for name in ("t", "u", "v", "kinetic", "potential", "collar_work"):
        np.testing.assert_allclose(getattr(sol, name), getattr(whole, name), rtol=1e-11, atol=1e-13, err_msg=name)


def test_file_holds_scene_versions_constants_coordinates(setup, run):
    directory, _ = run
    info = io.read_info(directory)
    assert _scene.parse(info.scene_text, "stored").data == setup.scene.data
    # both counts include the initial state
    assert info.status == "running" and info.saves_completed == setup.saves + 1 == info.saves_planned
    assert info.attrs["version_peridax"] == pdx.__version__ and "version_jax" in info.attrs
    assert info.material["shear_modulus"] == pytest.approx(float(setup.model.material.shear_modulus), rel=1e-15)
    np.testing.assert_allclose(info.grid["x"], (np.arange(20) + 0.5) * 0.05, rtol=1e-14)
    assert info.fields["damage"].shape == (setup.saves + 1, 20, 20) and info.diagnostics["crack_length"].shape == (
        setup.saves + 1,
    )
    with h5py.File(directory / io.RESULTS) as f:
        u = f["solution/u"]  # contiguous, allocated in full by the first commit: later commits write in place
        assert u.chunks is None and u.shape == (setup.saves + 1, 20, 20) and u.id.get_offset() is not None


def test_xdmf_reads_back_in_meshio_equal_to_the_results_file(run):
    """meshio's XDMF time-series reader gets the grid and, per save, u, v and damage: the HDF5 rows, exactly."""
    import meshio  # the test extra

    directory, _ = run
    info, sol = io.read_info(directory), io.load(directory)
    with h5py.File(directory / io.RESULTS) as f:
        xy = f["grid/xy"][()]
    with meshio.xdmf.TimeSeriesReader(directory / io.XDMF) as reader:
        points, cells = reader.read_points_cells()
        np.testing.assert_array_equal(points, xy)
        assert [c.type for c in cells] == ["quad"] and cells[0].data.shape == (19 * 19, 4)
        assert reader.num_steps == info.saves_completed == 5
        for k in range(reader.num_steps):
            t, point_data, _ = reader.read_data(k)
            assert t == float(sol.t[k])
            assert set(point_data) == {"u", "v", "damage"}
            for name, stored in (("u", sol.u[k]), ("v", sol.v[k]), ("damage", info.fields["damage"][k])):
                np.testing.assert_array_equal(point_data[name], np.asarray(stored).ravel(), err_msg=f"{name} at save {k}")


def test_xdmf_quads_are_the_grid_cells_counter_clockwise(run):
    directory, _ = run
    with h5py.File(directory / io.XDMF_DATA) as f:
        quads, xy = f["quads"][()], f["points"][()]
    corners = xy[quads]  # (cells, 4, 2)
    spacing = 0.05
    np.testing.assert_allclose(corners[:, 2] - corners[:, 0], spacing, rtol=1e-12)  # the opposite corner: +h in x and y
    edges = np.roll(corners, -1, axis=1) - corners
    area = 0.5 * np.sum(
        corners[..., 0] * np.roll(corners[..., 1], -1, axis=1) - np.roll(corners[..., 0], -1, axis=1) * corners[..., 1], axis=1
    )
    np.testing.assert_allclose(area, spacing**2, rtol=1e-12)  # shoelace: positive, one cell each
    np.testing.assert_allclose(np.abs(edges).sum(axis=-1), spacing, rtol=1e-12)


def test_xdmf_carries_the_crack_tips_and_crack_set_scalars_per_save(run):
    """The ``crack tips`` collection: per save with tips, those of /crack (exactly) and its scalars."""
    directory, _ = run
    crack = io.read_crack(directory)
    times = io.load(directory).t
    collections = ET.parse(directory / io.XDMF).getroot().findall("./Domain/Grid")
    assert [c.get("Name") for c in collections] == ["crack tips", "peridax"]
    grids = collections[0].findall("Grid")
    with_tips = [i for i, n in enumerate(crack["tip_count"]) if n > 0]
    assert with_tips and [int(g.get("Name")[4:]) for g in grids] == with_tips
    for i, g in zip(with_tips, grids):
        assert float(g.find("Time").get("Value")) == float(times[i])
        item = g.find("Geometry/DataItem")
        tips = np.array(item.text.split(), dtype=crack["tips"].dtype).reshape(-1, 2)
        np.testing.assert_array_equal(tips, crack["tips"][i, : crack["tip_count"][i]])
        for a in g.findall("Attribute"):
            name, value = a.get("Name"), a.find("DataItem").text
            assert np.array(value, dtype=crack[name].dtype) == crack[name][i], name
        assert {a.get("Name") for a in g.findall("Attribute")} == set(_xdmf.CRACK_SCALARS)


def test_resume_is_bit_for_bit(setup, run, tmp_path):
    _, sol = run
    _write_run(setup, tmp_path, stop_after=2)
    assert io.completed_saves(tmp_path) == 3
    _write_run(setup, tmp_path, checkpoint=io.read_checkpoint(tmp_path))
    _equal(pdx.io.load(tmp_path), sol)


def test_disk_full_stops_with_clear_error_and_keeps_chunks(setup, tmp_path, monkeypatch):
    real = _store.ResultsWriter._pwrite

    def pwrite(self, name, value, row=None):  # the third chunk (rows 3...) meets a full disk
        if name == "solution/u" and row == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, name, value, row)

    monkeypatch.setattr(_store.ResultsWriter, "_pwrite", pwrite)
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
    assert {
        "garbage": "truncated or corrupted",
        "truncated": "truncated or corrupted",
        "foreign": "not a peridax results file",
        "missing": "no such results file",
    }[damage] in str(info.value)


def test_missing_dataset_is_a_clear_error(run, tmp_path):
    directory, _ = run
    path = tmp_path / io.RESULTS
    shutil.copyfile(directory / io.RESULTS, path)
    with h5py.File(path, "a") as f:
        del f["solution/v"]
    with pytest.raises(io.ResultsError, match=f"{path}: damaged results file: cannot read /solution"):
        pdx.io.load(path)


# -- one process per folder -------------------------------------------------------------------------


def _holder_process(directory):
    """A child process that holds the folder's lock until killed."""
    code = "import sys, time; from peridax.io import _lock as _lock; _lock.acquire(sys.argv[1]); print('locked', flush=True); time.sleep(600)"
    p = subprocess.Popen(
        [sys.executable, "-c", code, str(directory)],
        stdout=subprocess.PIPE,
        text=True,
        env=dict(os.environ, PYTHONPATH=os.getcwd()),
    )
    assert p.stdout.readline().strip() == "locked"
    return p


def test_a_live_holder_is_refused_naming_it_and_once_killed_its_stale_lock_is_taken_over(setup, run):
    """One holder child: alive, reopen and create(overwrite) are refused naming it; SIGKILLed, its stale lock is taken over."""
    directory, _ = run
    holder = _holder_process(directory)
    try:
        with pytest.raises(
            io.ResultsError, match=rf"in use by another peridax process \(pid {holder.pid} on host {socket.gethostname()}\)"
        ):
            io.ResultsWriter.reopen(directory)
        with pytest.raises(io.ResultsError, match=rf"pid {holder.pid}"):
            io.ResultsWriter.create(
                directory,
                scene_text=setup.scene.text,
                name="x",
                info={},
                grid=_execute.grid_record(setup),
                saves=4,
                overwrite=True,
            )
        assert io.completed_saves(directory) == setup.saves + 1  # --overwrite deleted nothing under a live holder
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert (directory / _lock.LOCK).read_text().startswith(f"pid {holder.pid} ")  # its record is left behind
    writer = io.ResultsWriter.reopen(directory)
    try:
        assert writer.lock.previous.startswith(f"pid {holder.pid} ")
        assert (directory / _lock.LOCK).read_text().startswith(f"pid {os.getpid()} ")
        with pytest.raises(io.ResultsError, match=f"pid {os.getpid()}"):  # and it now holds the folder
            _lock.acquire(directory)
    finally:
        writer.close(xdmf=False)


def test_overwrite_deletes_only_the_files_peridax_writes(setup, run, tmp_path):
    directory = tmp_path / "out"
    shutil.copytree(run[0], directory)
    (directory / "energy.png").write_bytes(b"old figure")
    (directory / "holiday.png").write_bytes(b"not peridax's")
    with pytest.raises(io.ResultsError, match="already holds a run"):
        _write_run(setup, directory)
    writer = _execute.create_writer(setup, directory, overwrite=True)
    writer.close()
    assert (directory / "holiday.png").read_bytes() == b"not peridax's" and not (directory / "energy.png").exists()
    assert io.completed_saves(directory) == 0


def test_a_folder_with_figures_but_no_run_is_not_overwritten_silently(setup, tmp_path):
    (tmp_path / "energy.png").write_bytes(b"someone's figure")
    with pytest.raises(io.ResultsError, match=r"holds files a run would replace \(energy.png\)"):
        _write_run(setup, tmp_path)
    assert (tmp_path / "energy.png").read_bytes() == b"someone's figure"


# -- commits: O(chunk), and a crash between the data and the counter loses nothing -------------------


def test_a_commit_writes_only_its_chunk(setup, tmp_path, monkeypatch):
    """After the first commit no file is copied and each commit writes its rows, its slot and the 8-byte counter."""
    written, copies = [], []
    real_pwrite, real_copy = os.pwrite, shutil.copyfile
    monkeypatch.setattr(_store.os, "pwrite", lambda fd, data, at: written.append(len(data)) or real_pwrite(fd, data, at))
    monkeypatch.setattr(_store.shutil, "copyfile", lambda a, b: copies.append(a) or real_copy(a, b))
    starts = []
    real_append = io.ResultsWriter.append
    monkeypatch.setattr(
        io.ResultsWriter, "append", lambda self, *a, **k: starts.append(len(written)) or real_append(self, *a, **k)
    )
    parts = _write_run(setup, tmp_path)
    assert copies == [tmp_path / io.RESULTS]  # the first commit only (the skeleton is written fresh)
    per_commit = [b - a for a, b in zip(starts[1:], starts[2:] + [len(written)])]
    sizes = [sum(written[a:b]) for a, b in zip(starts[1:], starts[2:] + [len(written)])]
    part = parts[1]
    row = sum(np.asarray(v)[0].nbytes for v in _store.solution_series(part).values()) + 20 * 20 * 8 + 8  # + damage, crack length
    row += 8 * (7 + 2 * _execute.CrackTrack.MAX_TIPS)  # + the crack group: 7 numbers and the tip rows
    slot = (
        8
        + sum(
            v.nbytes
            for v in _store.checkpoint_arrays(io.Checkpoint.after_chunk(part, 2, setup.steps_per_save, setup.key)).values()
        )
        + sum(np.asarray(v).nbytes for v in _store.solution_scalars(part).values())
    )
    assert sizes == [row + slot + 8] * (setup.saves - 1) and len(set(per_commit)) == 1


def test_a_crash_before_the_counter_keeps_the_last_commit(setup, run, tmp_path, monkeypatch):
    _, sol = run
    real = _store.ResultsWriter._pwrite

    def pwrite(self, name, value, row=None):  # the process dies after writing chunk 3's data, before its counter
        if name == "commits" and int(value) == 3:
            raise KeyboardInterrupt
        return real(self, name, value, row)

    monkeypatch.setattr(_store.ResultsWriter, "_pwrite", pwrite)
    with pytest.raises(KeyboardInterrupt):
        _write_run(setup, tmp_path)
    monkeypatch.undo()
    loaded = pdx.io.load(tmp_path)
    assert loaded.t.shape == (3,) and io.read_checkpoint(tmp_path).chunk == 2
    np.testing.assert_array_equal(loaded.u, sol.u[:3])
    _write_run(setup, tmp_path, checkpoint=io.read_checkpoint(tmp_path))
    _equal(pdx.io.load(tmp_path), sol)


# -- damaged and hostile files --------------------------------------------------------------------


def test_damaged_metadata_is_a_clear_error(run, tmp_path):
    directory, _ = run
    data = bytearray((directory / io.RESULTS).read_bytes())
    at = data.find(io.FORMAT.encode()) - 24  # the global heap holding the root's string attributes
    data[at : at + 4] = bytes(b ^ 0xFF for b in data[at : at + 4])
    path = tmp_path / io.RESULTS
    path.write_bytes(bytes(data))
    for read in (pdx.io.load, io.read_info, io.read_checkpoint):
        with pytest.raises(io.ResultsError, match=f"{path}: damaged results file"):
            read(path)


@pytest.mark.parametrize("hostile", ["external link", "soft link", "external storage"])
def test_refuses_files_that_reach_outside_themselves(run, tmp_path, hostile):
    directory, _ = run
    secret = tmp_path / "secret.bin"
    secret.write_bytes(np.arange(5, dtype=np.float64).tobytes())
    path = tmp_path / io.RESULTS
    shutil.copyfile(directory / io.RESULTS, path)
    with h5py.File(path, "a") as f:
        if hostile == "external link":
            with h5py.File(tmp_path / "other.h5", "w") as g:
                g["t"] = np.arange(5.0)
            del f["solution/t"]
            f["solution/t"] = h5py.ExternalLink(str(tmp_path / "other.h5"), "/t")
        elif hostile == "soft link":
            f["diagnostics/alias"] = h5py.SoftLink("/solution/t")
        else:
            f.create_dataset("fields/leak", shape=(5,), dtype=np.float64, external=[(str(secret), 0, 40)])
    with pytest.raises(io.ResultsError, match=f"{path}: .*(Link|outside the file)"):
        pdx.io.load(path)


# -- self-describing files ------------------------------------------------------------------------


def test_every_dataset_has_units_and_a_description(run):
    directory, _ = run
    seen = []
    with h5py.File(directory / io.RESULTS) as f:
        f.visititems(
            lambda name, obj: (
                seen.append((name, obj.attrs.get("units"), obj.attrs.get("description")))
                if isinstance(obj, h5py.Dataset)
                else None
            )
        )
        assert f["material/density"].attrs["units"] == "kg/m^3" and f["material/shear_modulus"].attrs["units"] == "Pa"
        assert f["solution/potential"].attrs["units"] == "J/m" and f["solution/u"].attrs["units"] == "m"
    assert len(seen) > 40
    for name, unit, description in seen:
        assert unit is not None and description, name


def test_crack_history_takes_irreversibility_from_the_run(setup, run):
    """Given the run's Solution (read back from its results file), crack history chains the saves as the run did.

    The run is irreversible (its Solution holds the bond history), so the crack group's rows are
    what crack_history of that Solution gives; bare arrays say nothing of the run and need
    ``irreversible=``; an explicit value that contradicts the Solution is refused.
    """
    directory, _ = run
    sol, stored, g = io.load(directory / io.RESULTS), io.read_crack(directory / io.RESULTS), setup.boundary_displacement
    got = pdx.fracture.crack_history(setup.model, sol, collar=g)
    for name in ("t", "tip_count", "length", "off_crack_length", "process_zone_area"):
        np.testing.assert_allclose(got[name], stored[name], rtol=1e-12, atol=0, err_msg=name)
    with pytest.raises(TypeError, match=r"track_tips: irreversible must be given .* bare arrays"):
        pdx.fracture.track_tips(setup.model, np.asarray(sol.u), np.asarray(sol.t), collar=g)
    with pytest.raises(ValueError, match=r"irreversible=False contradicts the run: it was irreversible"):
        pdx.fracture.crack_history(setup.model, sol, collar=g, irreversible=False)
    reversible = pdx.Solution(t=sol.t, dt=sol.dt, first_bad_step=sol.first_bad_step, u=sol.u)  # no bond history
    unchained = pdx.fracture.track_tips(setup.model, np.asarray(sol.u), np.asarray(sol.t), collar=g, irreversible=False)
    np.testing.assert_array_equal(pdx.fracture.track_tips(setup.model, reversible, collar=g)["length"], unchained["length"])


def test_crack_group_is_crack_history_of_the_saves_with_units(setup, run):
    """The crack group, written chunk by chunk, holds what crack_history computes from the stored saves."""
    directory, sol = run
    stored = io.read_crack(directory / io.RESULTS)
    g = setup.boundary_displacement
    expected = pdx.fracture.crack_history(setup.model, np.asarray(sol.u), np.asarray(sol.t), collar=g, irreversible=True)
    for name in ("t", "tip_count", "length", "off_crack_length", "process_zone_area", "process_zone_size"):
        np.testing.assert_allclose(stored[name], expected[name], rtol=1e-12, atol=0, err_msg=name)
        assert stored["units"][name] == expected["units"][name]
    k = expected["tips"].shape[1]
    np.testing.assert_allclose(stored["tips"][:, :k], expected["tips"], rtol=1e-12, atol=0)
    assert stored["tips"].shape[1:] == (_execute.CrackTrack.MAX_TIPS, 2) and not stored["tips"][:, k:].any()
    # the chunk's speed is one-sided at the newest save: the last row differs until the run ends
    np.testing.assert_allclose(stored["speed"][:-2], expected["speed"][:-2], rtol=1e-9, atol=1e-12)
    assert io.read_info(directory / io.RESULTS).crack.keys() == set(expected) - {"units"}


def test_resumed_crack_group_equals_the_uninterrupted_one(setup, run, tmp_path):
    directory, _ = run
    _write_run(setup, tmp_path, stop_after=2)
    _write_run(setup, tmp_path, checkpoint=io.read_checkpoint(tmp_path / io.RESULTS))
    whole, resumed = io.read_crack(directory / io.RESULTS), io.read_crack(tmp_path / io.RESULTS)
    for name in whole:
        if name != "units":
            np.testing.assert_array_equal(resumed[name], whole[name], err_msg=name)
