"""omnideep: visual robot navigation with an omnidirectional camera."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("omnideep")  # one source of truth: pyproject.toml
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"
