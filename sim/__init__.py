"""The pybullet assembly cell, run as its own process (``python -m sim``)."""
