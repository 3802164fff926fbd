"""The commands of ``peridax`` (usage and top-level parser: :mod:`peridax.cli._usage`), their options and the dispatch.

Imported by :func:`peridax.cli.main` only once the command line is neither empty nor a request
for the help or the version: this module imports the library (jax, the model, the results files).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from .. import _startup, io
from .. import scene as _scene
from ..integrate import RunError
from ..scene import SceneError
from ._advise import add_advise, cmd_advise
from ._calibrate import add_calibrate, cmd_calibrate, numbers_as_values
from ._execute import create_writer, execute, print_header, redraw
from ._usage import top_level

INTERRUPTED = "peridax: interrupted; every committed chunk is kept (`peridax resume DIR` continues a run that had started)"


def dispatch(argv: list[str]) -> int:
    """Parse ``argv`` (the arguments after ``peridax``) and run its command; returns the exit status."""
    _startup.done()  # the imports are over: a Ctrl-C from here on is handled below
    args = parser().parse_args(numbers_as_values(argv))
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

HANDLERS = {
    "run": cmd_run,
    "scenes": cmd_scenes,
    "show": cmd_show,
    "resume": cmd_resume,
    "plot": cmd_plot,
    "calibrate": cmd_calibrate,
    "advise": cmd_advise,
}


def parser() -> argparse.ArgumentParser:
    """The full parser: the commands of :func:`._usage.top_level` with their handlers and options."""
    p, commands = top_level()
    for name, command in commands.items():
        command.set_defaults(command=HANDLERS[name])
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
