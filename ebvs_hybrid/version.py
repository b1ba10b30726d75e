"""The package version (one place: the package and the sweep journals read it)."""

__version__ = "0.1.0"
