"""The Zenoh bus protocol: key expressions, message types, encoding, session setup.

This is the one contract that the simulator and a real arm driver implement.
It imports nothing else of petricell.
"""
