"""Runs a cell: binds nets, skills, classifiers and the bus; lifecycle; safety.

Nothing imports this package. The ``cell`` command lives in :mod:`controller.cli`.
"""
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("petricell")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"
