"""The fields figure: each displacement frame on its own robust scale, so that a runaway cannot blank earlier frames.

Importing the figures (or the command line) selects no matplotlib backend.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from peridax import plots

ROOT = Path(__file__).resolve().parents[1]

N = 24
EXTENT = [0.0, 1.0, 0.0, 1.0]


def _frames(runaway: float = 95.0):
    """Three small standing-wave frames (amplitude 1e-3 m), then a runaway frame (u about ``runaway`` m)."""
    x = (np.arange(N) + 0.5) / N
    wave = np.sin(2 * np.pi * x)[:, None] * np.sin(2 * np.pi * x)[None, :]
    u = np.stack([1e-3 * c * wave for c in (1.0, 0.5, -0.8)] + [runaway * (1 + 0.1 * wave)])
    return u, np.zeros_like(u), np.linspace(0.0, 3.0, 4)


def _u_images(fig):
    axes = [ax for ax in fig.axes if ax.images and ax.get_title().startswith("u at")]
    return [ax.images[0] for ax in axes]


def _shown(image) -> np.ndarray:
    """The RGB colours the image draws (the colour map applied to its data with its limits)."""
    return np.asarray(image.to_rgba(image.get_array()))[..., :3]


def test_a_runaway_frame_does_not_change_an_earlier_frame_scale():
    u, damage, t = _frames()
    alone = plots._fields_figure(u[:3], damage[:3], t[:3], [0, 1, 2], EXTENT)
    with_runaway = plots._fields_figure(u, damage, t, [0, 1, 2, 3], EXTENT)
    before, after = _u_images(alone), _u_images(with_runaway)
    assert len(after) == 4
    for i in range(3):
        assert before[i].get_clim() == after[i].get_clim()
        low, high = after[i].get_clim()
        ranked = np.sort(np.abs(u[i]).ravel())  # the 99th percentile as a node's value: rank ceil(0.99 (n - 1))
        assert low == -high and high == ranked[int(np.ceil(0.99 * (ranked.size - 1)))]
    assert after[3].get_clim()[1] > 90  # the runaway frame is on its own (large) scale
    # not blank: most of frame 0 is drawn away from the colour of u = 0 (with one shared scale it is all white)
    zero = np.asarray(after[0].to_rgba(0.0))[:3]
    moved = np.linalg.norm(_shown(after[0]) - zero, axis=-1) > 0.1
    assert moved.mean() > 0.5


def test_each_frame_has_its_own_colour_bar_and_the_title_says_how_it_is_scaled():
    u, damage, t = _frames()
    fig = plots._fields_figure(u, damage, t, [0, 1, 2, 3], EXTENT)
    bars = [ax for ax in fig.axes if ax.get_ylabel().startswith("u (m)")]
    assert len(bars) == 4
    assert "99th percentile" in fig.get_suptitle() and "each frame" in fig.get_suptitle()


def test_the_scale_is_robust_to_a_few_runaway_nodes():
    u, *_ = _frames()
    spiked = u[0].copy()
    spiked[3, 5] = 1e6  # one node flown off: it saturates, it does not set the scale
    assert plots.frame_scale(spiked) < 2 * np.abs(u[0]).max()
    assert plots.frame_scale(np.zeros((4, 4))) == 1.0
    assert plots.frame_scale(np.full((4, 4), np.nan)) == 1.0
    sparse = np.zeros((10, 10))
    sparse[0, 0] = 2e-3  # fewer than 1% nodes nonzero: the percentile is 0, the maximum is used
    assert plots.frame_scale(sparse) == 2e-3


def test_importing_peridax_keeps_the_backend_a_notebook_selected():
    """A backend chosen before the import (svg here, as Jupyter chooses its inline one) is the backend after it."""
    code = (
        "import matplotlib; matplotlib.use('svg'); import peridax, peridax.plots, peridax.cli; "
        "print(matplotlib.get_backend(), matplotlib.rcParams['backend'])"
    )
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["svg", "svg"]
