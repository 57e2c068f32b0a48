"""The lock-step lookahead's bounds, for a ``--lookahead`` option (docs/protocol.md section 10).

Kept apart from :mod:`bus.lockstep`, which imports Zenoh, so that a command line parses without
it; the sim and ``cell sim`` both check the option with :func:`parse_lookahead`.
"""

from __future__ import annotations

import argparse
import math


def parse_lookahead(text: str) -> float:
    """A lock-step lookahead in seconds: a finite number in (0, 10]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or not 0.0 < value <= 10.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 10] s, got {text}")
    return value
