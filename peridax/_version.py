"""The package version, one place: ``peridax --version`` reads it without importing jax, results files record it."""

__version__ = "0.1.0"
