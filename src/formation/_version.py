"""The version of the package (re-exported as ``formation.__version__``; ``run.json`` records it)."""

__version__ = "0.1.0"
