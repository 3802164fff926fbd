"""The peridax command: run scenes, list and show them, resume interrupted runs, redraw figures, calibrate.

    peridax run [SCENE] [--out DIR] [--set key=value ...] [--overwrite]
    peridax scenes
    peridax show SCENE
    peridax resume DIR
    peridax plot DIR [--times T ...]
    peridax calibrate --shear-modulus G --wave-speed C --energy-release-rate GC --horizon EPS [...]
    peridax advise SCENE --target NAME=ERROR [...]

SCENE is the name of an embedded scene (see: peridax scenes) or a TOML file;
without one, run runs the mode III edge crack. The saved damage and crack length
count the bonds broken at each save (past the critical stretch now, or cut by a notch),
also in irreversible runs, where counting every bond that ever passed critical would add
the whole process zone swept by the tip.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from .. import _startup, io
from .. import scene as _scene
from .._version import __version__
from ..integrate import RunError
from ..scene import SceneError
from ._advise import add_advise, cmd_advise
from ._calibrate import add_calibrate, cmd_calibrate, numbers_as_values
from ._execute import create_writer, describe, execute, print_header, progress, redraw

__all__ = ["main", "describe", "progress"]

INTERRUPTED = "peridax: interrupted; every committed chunk is kept (`peridax resume DIR` continues a run that had started)"


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``peridax`` and ``python -m peridax``; returns the exit status."""
    _startup.done()  # the imports are over: a Ctrl-C from here on is handled below
    args = _parser().parse_args(numbers_as_values(sys.argv[1:] if argv is None else argv))
    try:
        return args.command(args)
    except KeyboardInterrupt:
        print(INTERRUPTED, file=sys.stderr)
        return 130
    except SceneError as e:
        print(f"peridax: error in the scene: {e}", file=sys.stderr)
        return 2
    except (io.ResultsError, RunError) as e:
        print(f"peridax: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:  # a figure or sidecar that cannot be written
        print(f"peridax: error: {e.filename or ''}: {e.strerror or e}", file=sys.stderr)
        return 1


# -- commands ---------------------------------------------------------------------------------------


def cmd_scenes(args) -> int:
    for name in _scene.embedded_scenes():
        scene = _scene.load(name)
        print(f"{name:24s} {scene.data['description']}")
    return 0


def cmd_show(args) -> int:
    if Path(args.scene).is_dir():
        print(io.read_info(Path(args.scene), with_fields=False).scene_text, end="")
    elif args.scene in _scene.embedded_scenes():
        print(_scene.embedded_scene_text(args.scene), end="")
    else:
        print(_scene.read_scene_file(args.scene), end="")
    return 0


def cmd_run(args) -> int:
    scene = _scene.load(args.scene, tuple(args.overrides))
    _check_name(scene)
    setup = _scene.build(scene)
    out = Path(args.out) if args.out else Path("runs") / scene.name
    writer = create_writer(setup, out, overwrite=args.overwrite)
    print_header(setup, out)
    return execute(setup, writer, checkpoint=None)


def _check_name(scene: _scene.Scene) -> None:
    """The scene name names the default output folder ``runs/<name>``: one plain path component only."""
    name = scene.name
    bad = (
        not name
        or name in (".", "..")
        or "/" in name
        or "\\" in name
        or os.sep in name
        or any(ord(c) < 32 or ord(c) == 127 for c in name)
    )
    if bad:
        why = f"{name!r} must be a plain folder name (no path separators, '..', absolute paths or control characters): runs/<name> is the default output folder"
        raise SceneError(scene.source, [("name", why)])


def cmd_resume(args) -> int:
    directory = Path(args.directory)
    writer = io.ResultsWriter.reopen(directory)  # the folder's lock first: nothing else may write while we read
    try:
        info = io.read_info(directory, with_fields=False)
        if info.status == "complete":
            print(f"{info.path}: the run is complete ({info.saves_completed} saves); nothing to resume")
            writer.close(xdmf=False)
            return 0
        setup = _scene.build(_scene.parse(info.scene_text, f"{info.path}:/scene"))
        checkpoint = io.read_checkpoint(directory) if info.saves_completed else None
        _check_resumable(info, setup, checkpoint)
    except BaseException:
        writer.close(xdmf=False)
        raise
    done = checkpoint.chunk if checkpoint else 0
    print(f"resuming {info.path} at save {done} of {setup.saves} (step {done * setup.steps_per_save} of {setup.steps})")
    return execute(setup, writer, checkpoint=checkpoint)


def _check_resumable(info: io.RunInfo, setup: _scene.Setup, checkpoint: io.Checkpoint | None) -> None:
    """Refuse a stored scene that does not describe the stored run (edited, swapped, or another run's)."""
    stored = info.attrs.get("scene_sha256")
    problems = (
        []
        if stored == io.scene_hash(info.scene_text)
        else [f"the scene's hash {io.scene_hash(info.scene_text)[:12]}... is not the {str(stored)[:12]}... stored at `run` time"]
    )
    expected = {"dt": setup.dt, "steps_per_save": setup.steps_per_save, "steps": setup.steps}
    problems += [
        f"{k} = {setup_value!r} from the scene, {info.material.get(k)!r} stored"
        for k, setup_value in expected.items()
        if info.material.get(k) != setup_value
    ]
    if info.saves_planned != setup.saves + 1:
        problems.append(f"the scene plans {setup.saves + 1} saves, the file {info.saves_planned}")
    if checkpoint is not None:
        if np.shape(checkpoint.u) != tuple(setup.model.grid.shape):
            problems.append(
                f"the checkpoint's u has shape {np.shape(checkpoint.u)}, the scene's grid {tuple(setup.model.grid.shape)}"
            )
        if not 0 < checkpoint.chunk <= setup.saves or checkpoint.chunk != info.saves_completed - 1:
            problems.append(
                f"the checkpoint is at chunk {checkpoint.chunk} with {info.saves_completed} saves of {setup.saves + 1}"
            )
    if problems:
        raise io.ResultsError(
            f"{info.path}: the stored scene does not match the stored run, refusing to resume: " + "; ".join(problems)
        )


def cmd_plot(args) -> int:
    directory = Path(args.directory)
    info = io.read_info(directory, with_fields=False)
    setup = _scene.build(_scene.parse(info.scene_text, f"{info.path}:/scene"))
    sol = io.load(directory)
    t_end = float(sol.t[-1])
    bad = [t for t in args.times or [] if not 0.0 <= t <= t_end]
    if bad:
        print(
            f"peridax plot: error: --times {' '.join(map(str, bad))}: each time must lie in [0, {t_end:.6g}] s (the saved run)",
            file=sys.stderr,
        )
        return 2
    paths = redraw(setup, info.path, np.asarray(sol.t), args.times)
    print("figures: " + ", ".join(str(p) for p in paths))
    return 0


# -- the parser -------------------------------------------------------------------------------------

_COMMANDS = (  # name, handler, help, description, positional (name, metavar, help) or None
    (
        "run",
        cmd_run,
        "run a scene (default: the mode III edge crack)",
        "Run a scene and write results.h5, results.xdmf and figures into DIR.",
        None,
    ),
    ("scenes", cmd_scenes, "list the embedded scenes", "List the embedded scenes.", None),
    (
        "show",
        cmd_show,
        "print a scene's TOML (to copy and edit)",
        "Print an embedded scene, a scene file, or the scene stored in a results folder.",
        ("scene", "SCENE", "embedded scene name, TOML file, or results folder"),
    ),
    (
        "resume",
        cmd_resume,
        "continue an interrupted run",
        "Continue the run in DIR from its last completed chunk (bit for bit what the uninterrupted run computes).",
        ("directory", "DIR", "folder holding results.h5"),
    ),
    (
        "plot",
        cmd_plot,
        "redraw the figures of a run",
        "Redraw fields.png, crack.png, energy.png and residual.png from DIR/results.h5.",
        ("directory", "DIR", "folder holding results.h5"),
    ),
    (
        "calibrate",
        cmd_calibrate,
        "fit f'(0), f_inf (and density) to measured constants",
        "Fit the material to a shear modulus, wave speed and fracture energy (SI units), for the "
        "continuum model or, with --spacing, for the discrete model on a grid of that spacing; print the "
        "targets, fitted parameters, residuals and identifiability, and optionally write the [material] table of a scene.",
        None,
    ),
    (
        "advise",
        cmd_advise,
        "the cheapest m, quadrature, dt and dtype of a scene that meet error targets",
        "Predict error and cost (time, memory) of each setting of SCENE (m = horizon / h, quadrature, dt / stable step, "
        "dtype) from the model's error formulas and short pilot runs, and print the cheapest settings that meet every "
        "--target (its help names the targets).",
        ("scene", "SCENE", "embedded scene name or TOML file"),
    ),
)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="peridax", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"peridax {__version__}")
    sub = p.add_subparsers(title="commands", metavar="COMMAND", required=True)
    commands = {}
    for name, handler, help, description, positional in _COMMANDS:
        commands[name] = sub.add_parser(name, help=help, description=description)
        commands[name].set_defaults(command=handler)
        if positional:
            commands[name].add_argument(positional[0], metavar=positional[1], help=positional[2])
    run = commands["run"]
    run.add_argument(
        "scene", nargs="?", default=None, metavar="SCENE", help="embedded scene name or TOML file (default: mode3_edge_crack)"
    )
    run.add_argument("--out", metavar="DIR", help="output folder (default: runs/<scene name>)")
    run.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scene key, e.g. --set grid.shape=[64,64] (TOML value syntax)",
    )
    run.add_argument("--overwrite", action="store_true", help="replace a run already in DIR")
    commands["plot"].add_argument("--times", type=float, nargs="+", metavar="T", help="times (s) of the field snapshots")
    add_calibrate(commands["calibrate"])
    add_advise(commands["advise"])
    return p
