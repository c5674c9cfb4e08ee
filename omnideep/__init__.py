"""omnideep: visual robot navigation with an omnidirectional camera."""

__version__ = "0.1.0"
