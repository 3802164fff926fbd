"""``peridax advise``: the cheapest settings of a scene that meet stated error targets, as a table."""

from __future__ import annotations

import argparse
import sys


def add_advise(a: argparse.ArgumentParser) -> None:
    """The options of ``peridax advise`` (its parser: ``cli._commands.parser``)."""
    from ..advise import FRACTIONS, RATIOS, TARGETS  # lazy: the parser (also built for --help) imports no JAX

    a.add_argument(
        "--target",
        dest="targets",
        action="append",
        type=_target,
        required=True,
        metavar="NAME=ERROR",
        help="a largest relative error, e.g. --target wave_speed=0.005; names: "
        + "; ".join(f"{k}: {v}" for k, v in TARGETS.items()),
    )
    a.add_argument("--seconds", type=float, metavar="S", help="time budget of the run (s; default 3600)")
    a.add_argument("--memory", type=float, metavar="MIB", help="memory budget of the run (MiB; default: the host's)")
    a.add_argument("--dtype", dest="dtypes", action="append", metavar="DTYPE", help="float32 (default) or float64 (repeatable)")
    a.add_argument("--ratios", type=int, nargs="+", default=list(RATIOS), metavar="M", help="m tried (default: %(default)s)")
    a.add_argument(
        "--fractions",
        type=float,
        nargs="+",
        default=list(FRACTIONS),
        metavar="F",
        help="dt / stable tried (default: %(default)s)",
    )
    a.add_argument(
        "--quadrature", dest="quadratures", action="append", metavar="RULE", help="rules tried (default: all; repeatable)"
    )
    a.add_argument("--rate", type=float, metavar="R", help="bond updates per second (default: measured by a short timed run)")


def _target(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        return name.strip(), float(value) if sep else float("nan")
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} must be NAME=ERROR, e.g. wave_speed=0.005") from None


def cmd_advise(args) -> int:
    import jax

    from ..advise import recommend  # lazy, as above; after the x64 switch

    if args.dtypes and "float64" in args.dtypes:
        jax.config.update("jax_enable_x64", True)
    budget = {k: v for k, v in (("seconds", args.seconds), ("memory", args.memory and args.memory * 2**20)) if v is not None}
    try:
        rec = recommend(
            args.scene,
            dict(args.targets),
            budget=budget,
            dtypes=args.dtypes,
            ratios=args.ratios,
            fractions=args.fractions,
            quadratures=args.quadratures,
            rate=args.rate,
        )
    except (ValueError, TypeError) as e:
        print(f"peridax advise: error: {e}", file=sys.stderr)
        return 2
    print(rec.table())
    print(f"run it: peridax run {args.scene} " + " ".join(f"--set {o}" for o in rec.best.overrides()))
    return 0
