"""``peridax calibrate``: its options, negative numbers taken as values, and the command."""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

from .. import io
from .._units import with_unit as _u
from ..calibration import calibrate, calibration_table, fit_to_toml
from ..model import INFLUENCES, POTENTIALS, QUADRATURES, Grid


def add_calibrate(c: argparse.ArgumentParser) -> None:
    """The options of ``peridax calibrate`` (its parser: ``cli._commands.parser``)."""
    c.add_argument("--shear-modulus", type=_positive, metavar="G", help=_u("shear modulus G", "shear_modulus"))
    c.add_argument(
        "--wave-speed", type=_positive, metavar="C", help=_u("shear wave speed c_s", "wave_speed") + "; fixes the density with G"
    )
    c.add_argument(
        "--energy-release-rate", type=_positive, metavar="GC", help=_u("critical energy release rate G_c", "energy_release_rate")
    )
    c.add_argument("--horizon", type=_positive, required=True, metavar="EPS", help=_u("horizon eps", "horizon"))
    c.add_argument(
        "--density", type=_positive, metavar="RHO", help=_u("density rho", "density") + ", when no wave speed is given"
    )
    c.add_argument("--potential", default="exponential", choices=sorted(POTENTIALS), help="bond potential (default: %(default)s)")
    c.add_argument(
        "--influence", default="linear", choices=sorted(INFLUENCES), help="influence function J (default: %(default)s)"
    )
    c.add_argument(
        "--spacing", type=_positive, metavar="H", help=_u("calibrate the discrete model on a grid of this spacing", "spacing")
    )
    c.add_argument(
        "--quadrature",
        default="partial_area",
        choices=QUADRATURES,
        help="quadrature of the discrete model (default: %(default)s)",
    )
    c.add_argument("--out", metavar="FILE", help="write the fitted [material] table (TOML) to FILE")
    c.add_argument("--overwrite", action="store_true", help="replace FILE if it exists")


_CALIBRATE_NUMBERS = ("--shear-modulus", "--wave-speed", "--energy-release-rate", "--horizon", "--density", "--spacing")
_TARGETS = ("--shear-modulus", "--wave-speed", "--energy-release-rate")
_NEGATIVE = re.compile(r"-(\d+\.?\d*|\.\d+)(e[-+]?\d+)?|-(inf|infinity|nan)", re.IGNORECASE)


def numbers_as_values(argv: list[str]) -> list[str]:
    """``--horizon -1e-3`` as ``--horizon=-1e-3``: argparse takes ``-1e-3`` for an option, and its error would not say the range."""
    out: list[str] = []
    for arg in argv:
        if out and out[-1] in _CALIBRATE_NUMBERS and _NEGATIVE.fullmatch(arg):
            out[-1] = f"{out[-1]}={arg}"
        else:
            out.append(arg)
    return out


def _positive(text: str) -> float:
    """An argparse type: a finite number > 0 (argparse names the option in its error)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, in (0, inf); got {text!r}")
    return value


def cmd_calibrate(args) -> int:
    targets = {
        "shear_modulus": args.shear_modulus,
        "wave_speed": args.wave_speed,
        "energy_release_rate": args.energy_release_rate,
    }
    if all(v is None for v in targets.values()):
        print(f"peridax calibrate: error: give at least one target: {', '.join(_TARGETS)}", file=sys.stderr)
        return 2
    if args.out and Path(args.out).exists() and not args.overwrite:
        raise io.ResultsError(f"{args.out}: exists; pass --overwrite to replace it")
    grid = None
    try:
        if args.spacing is not None:
            # G_h and G_c,h depend on m = eps / h alone: a grid a few horizons wide suffices
            n = max(8, int(math.ceil(4 * args.horizon / args.spacing)))
            grid = Grid((n, n), args.spacing, boundary="periodic")
        fit = calibrate(
            **targets,
            horizon=args.horizon,
            density=args.density,
            potential=args.potential,
            influence=args.influence,
            grid=grid,
            quadrature=args.quadrature,
        )
    except (ValueError, TypeError) as e:
        print(f"peridax calibrate: error: {e}", file=sys.stderr)
        return 2
    print(calibration_table(fit))
    if args.out:
        io.write_text(args.out, fit_to_toml(fit), overwrite=args.overwrite)
        print(f"\nwrote the [material] table to {args.out}")
    return 0 if fit.converged else 1
