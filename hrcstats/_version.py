"""The version of hrcstats, in a module of its own so that any module can import it without
importing the package (and what the package imports)."""

__version__ = "0.1.0"
