"""``python -m peridax``: the same command line as ``peridax``."""

try:
    from .cli import main
except KeyboardInterrupt:  # Ctrl-C while the libraries load: the same one-line exit as later
    import sys

    print("peridax: interrupted; every committed chunk is kept (`peridax resume DIR` continues a run that had started)", file=sys.stderr)
    raise SystemExit(130) from None

raise SystemExit(main())
