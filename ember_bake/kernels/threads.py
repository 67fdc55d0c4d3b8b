"""How many threads a piece of work gets.

A parallel numba loop costs a few microseconds to launch on an idle machine, but when another process holds
the cores a two-thread omp loop can wait for a core for milliseconds (docs/facts.md: a 64^2 step went from
1 ms to 800 ms). Work too small to gain from a second thread therefore runs on one. Results do not depend on
the thread count (every parallel reduction sums fixed chunks in a fixed order), so this changes only time.
"""
from contextlib import contextmanager

import numba as nb

# Below this many cells (or particles) a step runs on one thread.
SERIAL_BELOW = 32 * 32 * 32


@contextmanager
def threads_for(work_items: int, serial_below: int = SERIAL_BELOW):
    """Run the block on one thread when ``work_items`` is below ``serial_below``, else on all allowed."""
    threads = nb.get_num_threads()
    serial = threads > 1 and work_items < serial_below
    if serial:
        nb.set_num_threads(1)
    try:
        yield
    finally:
        if serial:
            nb.set_num_threads(threads)
