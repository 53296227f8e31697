"""The package version (written into every snapshot file)."""

__version__ = "0.1.0"
