"""Petri-net model, YAML/PNML I/O, execution semantics and analysis.

Knows nothing of robots and imports nothing else of petricell.
"""
