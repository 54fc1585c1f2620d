"""Run the sparse tests single-threaded.

Results do not depend on the thread count; on a shared 2-core machine every multi-threaded op in a
tiny test can wait a scheduler slice for a descheduled OpenMP thread, which makes the suite 20x
slower. Tests that need several threads (spconv's race) set them explicitly.
"""

from collections.abc import Iterator

import pytest
import torch


@pytest.fixture(autouse=True)
def single_threaded() -> Iterator[None]:
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)
