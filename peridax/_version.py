"""The package version, one place (read by the command line and written into results files)."""

__version__ = "0.1.0"
