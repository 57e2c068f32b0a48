"""What the torch models share: a bounded number of CPU threads while they train or predict."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch


@contextmanager
def threads(n: int) -> Iterator[None]:
    """torch on ``n`` threads inside the block, the previous count restored after it (the
    machine is shared: a controller, a simulator, other trainings)."""
    previous = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)
