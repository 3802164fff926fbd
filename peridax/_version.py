"""The package version, in a module of its own so that ``peridax --version`` reads it without importing jax."""

__version__ = "0.1.0"
