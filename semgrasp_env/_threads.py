"""Torch's intra-op thread count for a block: :func:`torch_threads`.

The networks run here are small (MLPs of a few 256-unit layers, the synthesis energy); on
a machine with few cores, torch's default of one thread per core makes them slower, not
faster, as soon as anything else runs beside them: a Shadow PPO episode took 1.6-4.1 s
with two threads while another process ran, 0.56 s with one (2-core machine; the scripted
controller: 0.3 s).
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator

__all__ = ["torch_threads"]


@contextlib.contextmanager
def torch_threads(n: int = 1) -> Iterator[None]:
    """Run the block with ``torch.set_num_threads(n)``, then put the old count back.

    Torch is not imported for it: where no torch is loaded, nothing in the block runs a
    torch network that the setting could speed up, and the block runs as it is.
    """
    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)
