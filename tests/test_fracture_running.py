"""A small copy of the default scene: its running crack measured by the crack set, through `peridax run` (docs/fracture.md, "Running cracks").

One run is shared by the tests: the default scene file at 64^2 (the same 1 m plate, notch, load
and m = 3; h = 1/64, eps = 3/64), figures off. Coarser copies at m = 3 are not a straight
crack: at 48^2 and 56^2 (eps/H = 1/16, 1/18.7) a stationary jump across a vertical line of
faces opens beside the crack (a branch), so their crack set is longer than the tip's x by
the branch (docs/fracture.md).
"""

import numpy as np
import pytest

import peridax as pdx
from peridax import cli, io


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("default")
    small = ["grid.shape=[64,64]", "material.horizon=0.046875", "outputs.figures=false"]
    assert cli.main(["run", "--out", str(out)] + [a for item in small for a in ("--set", item)]) == 0
    return out, io.read_crack(out / io.RESULTS), io.read_info(out / io.RESULTS)


@pytest.mark.slow
def test_crack_never_shrinks_and_its_length_is_the_tip_track(run):
    _, crack, _ = run
    length, tips, count = crack["length"], crack["tips"], crack["tip_count"]
    assert np.all(np.diff(length) >= 0)
    assert np.all(count[1:] == 1)  # one straight crack from the notch: one tip
    tip_x = tips[:, 0, 0]
    assert np.all(np.abs(tips[1:, 0, 1] - 0.5) < 0.02)  # on the notch's line y = 0.5 m
    # crack-set length = tip - left edge at every save after the first (measured: within 2.6%, at t = 1.0 s)
    np.testing.assert_allclose(length[1:], tip_x[1:], rtol=0.03)
    assert tip_x[-1] > 0.9 and tip_x[0] == pytest.approx(0.3, abs=0.011)  # from the notch tip to near the right edge


def test_summary_speed_is_the_slope_of_the_tip_track(run):
    _, crack, _ = run
    t, tip_x, speed = crack["t"], crack["tips"][:, 0, 0], crack["speed"]
    slope = pdx.fracture.crack_speed(t, tip_x)  # the same 5-save window, on the tip's x
    moving = slope > 0.25 * slope.max()
    assert moving.sum() >= 10
    peak = int(np.argmax(speed))  # the summary's "fastest" speed
    assert speed[peak] == pytest.approx(slope[peak], rel=0.03)
    run_speed = np.polyfit(t[moving], crack["length"][moving], 1)[0]  # over the whole run of the crack
    assert run_speed == pytest.approx(np.polyfit(t[moving], tip_x[moving], 1)[0], rel=0.03)
    # save by save, length - tip moves by up to one face spacing (h = 1/64 m: the face grid)
    # within a 5-save window spanning 0.4 s: up to 0.039 m/s between the two slopes (measured 0.022)
    np.testing.assert_allclose(speed[moving], slope[moving], rtol=0, atol=(1 / 64) / 0.4)


def test_summary_and_status(run):
    out, crack, info = run
    assert info.attrs["summary_crack_length"] == pytest.approx(crack["length"][-1], rel=1e-12)
    assert info.attrs["summary_crack_speed"] == pytest.approx(crack["speed"][-1], rel=1e-12, abs=1e-12)
    assert info.attrs["summary_all_broken_bonds_length"] > crack["length"][-1]  # the process zone and the wake's spots
    assert crack["units"]["speed"] == "m/s" and crack["units"]["process_zone_area"] == "m^2"
    assert np.all(crack["speed"] < info.material["wave_speed"])  # below c_s
